"""What the paper's tables and figures and the studies share: run declarations, paths, rendering.

No script imports another folder's script (tests/test_reports_layout.py); what two of them need lives here.
"""
