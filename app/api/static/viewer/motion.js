// The viewer's arithmetic, without three.js: the responses as one timeline of motions, the
// quintic between trajectory points (what ROS's joint_trajectory_controller executes), the
// samples sent to /v1/fk and /v1/check, and the surroundings merged by name.
//
// app/view.py mirrors `timeline`, `sampleTimes` and `heldRuns` in Python for `citrus-planner
// plan --view` (tests/viewer check that both give the same samples).

export const SAMPLE_RATE_HZ = 30;
export const MAX_SAMPLES = 2000;

// -- the quintic between two trajectory points ------------------------------------------------

// Position, velocity and acceleration at `s` seconds after point `a`, on the quintic through
// both points' position, velocity and acceleration, `T` seconds apart (per joint).
export function quintic(a, b, T, s) {
  const n = a.positions.length;
  const q = new Array(n);
  const qd = new Array(n);
  const qdd = new Array(n);
  if (!(T > 0)) {
    for (let j = 0; j < n; j++) {
      q[j] = b.positions[j];
      qd[j] = (b.velocities || [])[j] || 0;
      qdd[j] = (b.accelerations || [])[j] || 0;
    }
    return { q, qd, qdd };
  }
  const T2 = T * T;
  const T3 = T2 * T;
  const T4 = T3 * T;
  const T5 = T4 * T;
  for (let j = 0; j < n; j++) {
    const p0 = a.positions[j];
    const p1 = b.positions[j];
    const v0 = (a.velocities || [])[j] || 0;
    const v1 = (b.velocities || [])[j] || 0;
    const a0 = (a.accelerations || [])[j] || 0;
    const a1 = (b.accelerations || [])[j] || 0;
    const c3 = (20 * (p1 - p0) - (8 * v1 + 12 * v0) * T - (3 * a0 - a1) * T2) / (2 * T3);
    const c4 = (30 * (p0 - p1) + (14 * v1 + 16 * v0) * T + (3 * a0 - 2 * a1) * T2) / (2 * T4);
    const c5 = (12 * (p1 - p0) - 6 * (v1 + v0) * T - (a0 - a1) * T2) / (2 * T5);
    q[j] = p0 + s * (v0 + s * (a0 / 2 + s * (c3 + s * (c4 + s * c5))));
    qd[j] = v0 + s * (a0 + s * (3 * c3 + s * (4 * c4 + s * 5 * c5)));
    qdd[j] = a0 + s * (6 * c3 + s * (12 * c4 + s * 20 * c5));
  }
  return { q, qd, qdd };
}

// The state of a JointTrajectory at `t` seconds from its start (clamped to its ends).
export function trajectoryAt(traj, t) {
  const pts = traj.points;
  if (pts.length === 0) return null;
  if (pts.length === 1 || t <= pts[0].time_from_start) return quintic(pts[0], pts[0], 0, 0);
  const last = pts[pts.length - 1];
  if (t >= last.time_from_start) return quintic(last, last, 0, 0);
  let lo = 0;
  let hi = pts.length - 1;
  while (hi - lo > 1) {  // the last point whose time is <= t
    const mid = (lo + hi) >> 1;
    if (pts[mid].time_from_start <= t) lo = mid; else hi = mid;
  }
  const a = pts[lo];
  const b = pts[hi];
  return quintic(a, b, b.time_from_start - a.time_from_start, t - a.time_from_start);
}

// -- the responses as one timeline --------------------------------------------------------------

function fruitOfRequest(f, index) {
  if (!f || !Array.isArray(f.position)) return null;
  return { index, position: f.position, radius: f.radius ?? 0.04, approach: null };
}

function approachOf(ap) {
  if (!ap || !Array.isArray(ap.direction)) return null;
  return { direction: ap.direction, distance_m: ap.distance_m ?? 0,
           pregrasp_time_s: ap.pregrasp_time_s ?? null };
}

// One answer of /v1/plan or /v1/plan/cycle as the viewer's timeline:
// {cycle, status, message, start, motions: [{label, kind, fruit, traj, t0, t1, offset}],
//  events: [{t, label, action, fruit}], fruits: [{index, position, radius, status, approach,
//  heldFrom, heldUntil}], duration}. A plan's `trajectory` runs to the fruit (through the
// pre-grasp pose, an event here) and its `retreat` follows the gripper's closing; a cycle's
// `fruits[].steps` are its motions and gripper actions in execution order.
export function timeline(request, response) {
  const cycle = Array.isArray(request && request.fruits);
  const out = { cycle, status: response.status ?? null, message: "", start: response.start ?? request.start,
                motions: [], events: [], fruits: [], duration: 0 };
  let t = 0;
  const add = (label, kind, traj, fruit) => {
    if (!traj || !Array.isArray(traj.points) || traj.points.length === 0) return false;
    const t0 = traj.points[0].time_from_start;
    const t1 = traj.points[traj.points.length - 1].time_from_start;
    out.motions.push({ label, kind, fruit, traj, t0: t, t1: t + (t1 - t0), offset: t0 });
    t += t1 - t0;
    return true;
  };
  const event = (action, fruit, at = t, label = `gripper ${action}`) =>
    out.events.push({ t: at, action, fruit, label });
  const pregrasp = (ap, fruit) => {
    const m = out.motions[out.motions.length - 1];
    if (ap && ap.pregrasp_time_s != null) event("pregrasp", fruit, m.t0 + ap.pregrasp_time_s - m.offset, "pre-grasp pose");
  };
  if (!cycle) {
    const fruit = fruitOfRequest(request.fruit, 0);
    const ap = approachOf(response.approach);
    if (fruit) out.fruits.push({ ...fruit, status: response.status, approach: ap });
    if (add(fruit ? "to the fruit" : "to the goal", "picking", response.trajectory, 0)) {
      pregrasp(ap, 0);
      if (response.retreat) {
        event("close", 0);
        add("retreat", "retreat", response.retreat, 0);
      }
    }
    if (response.status && response.status !== "reached") {
      out.message = `${response.status}${response.reason ? `: ${response.reason}` : ""}`;
    } else if (!response.trajectory) {
      out.message = "not timed (motion.timing: false): no trajectory to play";
    }
  } else {
    const byIndex = new Map();
    (request.fruits || []).forEach((f, i) => {
      const fr = fruitOfRequest(f, i);
      if (fr) byIndex.set(i, { ...fr, status: "not planned" });
    });
    for (const f of response.fruits || []) {
      const entry = byIndex.get(f.index) || { index: f.index, position: null };
      entry.status = f.status;
      entry.reason = f.reason ?? null;
      entry.approach = approachOf(f.approach);
      byIndex.set(f.index, entry);
      for (const step of f.steps || []) {
        if (step.type === "gripper") event(step.action, f.index);
        else if (add(`fruit ${f.index}: ${step.kind}`, step.kind, step.trajectory, f.index)
                 && step.kind === "picking") pregrasp(entry.approach, f.index);
      }
    }
    out.fruits = [...byIndex.values()].filter((f) => f.position);
    const picked = (response.picked || []).length;
    const skipped = (response.skipped || []).length;
    out.status = skipped ? (picked ? "partly picked" : "nothing picked") : "picked";
    out.message = `${picked} picked, ${skipped} skipped`;
  }
  out.duration = t;
  for (const f of out.fruits) {
    const close = out.events.find((e) => e.action === "close" && e.fruit === f.index);
    const open = out.events.find((e) => e.action === "open" && e.fruit === f.index);
    f.heldFrom = close ? close.t : null;
    f.heldUntil = open ? open.t : null;
  }
  return out;
}

// The fruit held at time `t` (from the gripper's closing to its opening), or null.
export function heldAt(tl, t) {
  for (const f of tl.fruits) {
    if (f.heldFrom != null && t >= f.heldFrom && (f.heldUntil == null || t < f.heldUntil)) return f;
  }
  return null;
}

// Runs of consecutive sample indices [from, to) holding the same fruit (or none): each is one
// /v1/check path, with the held fruit's radius when there is one.
export function heldRuns(tl, times) {
  const runs = [];
  times.forEach((t, i) => {
    const f = heldAt(tl, t);
    const radius = f ? f.radius : null;
    const last = runs[runs.length - 1];
    if (last && last.radius === radius && last.fruit === (f ? f.index : null)) last.to = i + 1;
    else runs.push({ from: i, to: i + 1, radius, fruit: f ? f.index : null });
  });
  return runs;
}

// The configuration at time `t` of a timeline (the start when nothing moves).
export function configurationAt(tl, t) {
  const ms = tl.motions;
  if (ms.length === 0) return { q: tl.start, qd: tl.start.map(() => 0), motion: -1 };
  let k = 0;
  while (k < ms.length - 1 && t > ms[k].t1) k++;
  const m = ms[k];
  const s = Math.min(Math.max(t, m.t0), m.t1) - m.t0 + m.offset;
  const st = trajectoryAt(m.traj, s);
  return { q: st.q, qd: st.qd, motion: k };
}

// Sample times: `rate` Hz over the whole timeline, at most `max` samples (the rate is lowered
// for long cycles), the end included.
export function sampleTimes(duration, rate = SAMPLE_RATE_HZ, max = MAX_SAMPLES) {
  if (!(duration > 0)) return [0];
  let n = Math.floor(duration * rate + 1e-9) + 1;  // the samples i / rate
  let step = 1 / rate;
  if (n + 1 > max) {
    n = max;
    step = duration / (max - 1);
  }
  const ts = [];
  for (let i = 0; i < n; i++) ts.push(Math.min(duration, i * step));
  if (ts[ts.length - 1] < duration - 1e-9) ts.push(duration);
  return ts;
}

// -- between samples ---------------------------------------------------------------------------

// The index of the last sample at or before `t`, and how far towards the next one (0..1).
export function bracket(times, t) {
  const n = times.length;
  if (n === 0 || t <= times[0]) return { i: 0, w: 0 };
  if (t >= times[n - 1]) return { i: n - 1, w: 0 };
  let lo = 0;
  let hi = n - 1;
  while (hi - lo > 1) {
    const mid = (lo + hi) >> 1;
    if (times[mid] <= t) lo = mid; else hi = mid;
  }
  return { i: lo, w: (t - times[lo]) / (times[hi] - times[lo]) };
}

export function lerp3(a, b, w) {
  return [a[0] + (b[0] - a[0]) * w, a[1] + (b[1] - a[1]) * w, a[2] + (b[2] - a[2]) * w];
}

// -- the robot's surroundings ------------------------------------------------------------------

// The robot's entries with a request's merged by name, as the service merges them: a known name
// replaces the entry, `enabled: false` removes it, a new name adds one.
export function mergeEnvironment(robotEntries, requestEntries) {
  const byName = new Map();
  for (const e of robotEntries || []) if (e.enabled !== false) byName.set(e.name, e);
  for (const e of requestEntries || []) {
    if (e.enabled === false) byName.delete(e.name);
    else byName.set(e.name, e);
  }
  return [...byName.values()];
}

// The request's scene as three lists (never undefined).
export function sceneOf(request) {
  const s = (request && request.scene) || {};
  return { spheres: s.spheres || [], segments: s.segments || [], boxes: s.boxes || [] };
}
