"""One renderer per report kind (``report.kind`` in reports/NAME.toml): ``render(report)``.

Each module reads its campaigns' rows through ``report.data(campaign_id)`` (the results store) and
adds figures, tables and computed text to the report (compare.report).
"""
