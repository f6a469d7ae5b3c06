"""The paper's reproduction: :mod:`.reproduce` runs the registered groups in parallel,
:mod:`.report` and :mod:`.html_report` write ``report.md`` and ``report.html``,
:mod:`.values` holds the paper's reported errors (Tables 4-11, ``data/``)."""
