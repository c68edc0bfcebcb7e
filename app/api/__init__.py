"""The HTTP service: routes, worker pool, error mapping, settings (no numerics here).

``create_app`` lives in ``app.api.main``; this package's import stays light because worker
processes import ``app.api.pool`` before they load the numeric core.
"""
