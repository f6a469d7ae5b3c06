"""Experiments of Section 4 of Li et al., Sensors 2024: cases, metrics (Eq. 51), figures,
the paper's reported errors (Tables 4-11) and the Markdown report."""
