"""Build the API reference from the docstrings with pdoc; exit 1 on any warning.

    python docs/api/build.py [OUT]      # default OUT: docs/api/html (not committed)

It needs pdoc, from the ``docs`` extra (``pip install -e ".[docs]"``); without it the
script says so in one line and exits with status 2.

Every module of the package is documented (found by walking the package, so a new
module is included without editing this file). pdoc reports problems it finds
(a docstring it cannot parse, an annotation it cannot evaluate, a module that
fails to import) as Python warnings: they are printed and make the build fail.
tests/test_api_docs.py runs this.
"""
from __future__ import annotations

import pkgutil
import re
import sys
import warnings
from pathlib import Path

HERE = Path(__file__).resolve().parent


def modules() -> list[str]:
    """The package and its direct submodules; pdoc adds the modules of each subpackage
    (``filament`` itself has ``__all__``, which would hide them)."""
    import filament

    for name in filament.__all__:   # names loaded on first use (run_scene) become attributes
        getattr(filament, name)
    return ["filament"] + sorted(info.name for info in pkgutil.iter_modules(filament.__path__, "filament."))


#: Sphinx cross-reference roles (:func:`x`, :class:`~a.B`) are not pdoc syntax: they
#: become `x`, which pdoc links to the object when the name resolves
_ROLE = re.compile(r":(?:func|class|meth|mod|attr|data|obj|exc):`~?([^`]+)`")


def _with_roles_as_code(convert):
    def wrapped(docstring, docformat, source_file):
        return convert(_ROLE.sub(r"`\1`", docstring), docformat, source_file)

    wrapped.cache_clear = getattr(convert, "cache_clear", lambda: None)
    return wrapped


def build(out: Path, names: list[str] | None = None) -> list[str]:
    """Write the HTML of ``names`` (default: :func:`modules`) into ``out``; return the
    warnings pdoc raised."""
    import pdoc
    import pdoc.docstrings
    import pdoc.render

    if not hasattr(pdoc.docstrings.convert, "__wrapped_roles__"):
        pdoc.docstrings.convert = _with_roles_as_code(pdoc.docstrings.convert)
        pdoc.docstrings.convert.__wrapped_roles__ = True
    pdoc.render.configure(docformat="restructuredtext", footer_text="filament API reference",
                          search=True, show_source=True)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        pdoc.pdoc(*(names or modules()), output_directory=out)
    return [f"{w.category.__name__}: {w.message}" for w in caught
            if "pdoc" in (w.filename or "") or issubclass(w.category, UserWarning)]


#: the one line printed when pdoc is not installed
NO_PDOC = 'error: the API reference needs pdoc, from the docs extra: pip install -e ".[docs]"'


def main(argv: list[str]) -> int:
    out = Path(argv[0]) if argv else HERE / "html"
    try:
        import pdoc  # noqa: F401
    except ImportError as exc:
        if exc.name != "pdoc":
            raise
        print(NO_PDOC, file=sys.stderr)
        return 2
    problems = build(out)
    for p in problems:
        print(f"warning: {p}", file=sys.stderr)
    n = len(list(out.rglob("*.html")))
    print(f"API reference: {n} pages in {out}" + (f", {len(problems)} warnings" if problems else ""))
    return 1 if problems else 0


if __name__ == "__main__":
    raise SystemExit(main(sys.argv[1:]))
