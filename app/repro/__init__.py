"""Reproduction of Tang et al. 2021, section 4: the paper's figures and tables from the core.

``reproduce(out_dir)`` runs every experiment on the service's own fields and planning loop, the
field alone, and writes PNG figures, ``results.json`` and ``report.md``. One module per
experiment: ``surfaces`` (4.1, Figures 7-8), ``tpnr`` (4.2, Figures 9-10), ``lmt`` (4.3, Figures
11-12), ``ec63m`` (4.4, Figure 13 and Table 7), ``sensitivity`` (Table 7 under other loop
settings), ``ablation`` (what each part of IAPF buys, over many scenes; the arm case where F_t
frees the field), ``cycle`` (4.5, the picking cycle on our PSE tree: Figures 14-16 and Table 8);
``plane`` holds the plane experiments' shared setup, ``plotting`` the figures' helpers,
``world`` the robot the arm runs use, ``docsync`` the check of ``docs/reproduction.md``
against a run. Run it with ``citrus-planner reproduce --out DIR`` or
``python -m app.repro --out DIR``.
"""

from app.repro.report import FIGURES, REPORT, RESULTS, load_results, reproduce

__all__ = ["FIGURES", "REPORT", "RESULTS", "load_results", "reproduce"]
