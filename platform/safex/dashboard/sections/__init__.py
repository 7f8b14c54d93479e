"""The page's views, one module each; every one returns a `markup.Section` (or None when
the sweep has no runs of its kind, so a view appears only where it has something to say).
"""
