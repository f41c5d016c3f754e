"""The overview of the comparison report: its figures (:mod:`throttlelab.overview.plots`,
plotting layer); the findings in words are in :mod:`throttlelab.report_findings`.

Nothing is imported here, so that importing the package stays cheap.
"""
