"""MkDocs hook: the docstrings' Sphinx roles (``:class:`x```, ``:func:`~a.b```) shown as plain code in the API
reference, as ``help()`` readers see them (mkdocstrings renders numpydoc sections but not these roles)."""

import re

_ROLE = re.compile(r":(?:py:)?(?:class|func|meth|attr|mod|data|exc|obj):(?=<code>)")
_TILDE = re.compile(r"<code>~(?:[\w]+\.)*([\w]+)</code>")


def on_page_content(html: str, **kwargs) -> str:
    return _TILDE.sub(r"<code>\1</code>", _ROLE.sub("", html))
