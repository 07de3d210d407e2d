"""The ``cli-help`` directive: every ``fiberdesign`` command's ``--help``, read from the parser itself.

Written here because the page must show the parser as it is (one directive of a few lines; the
sphinx-argparse package would add a dependency and its own layout for the same text).
"""

from docutils import nodes
from sphinx.util.docutils import SphinxDirective


class CliHelp(SphinxDirective):
    """A section per command, each with the text ``fiberdesign COMMAND --help`` prints."""

    def run(self):
        import argparse

        from fiberdesign.cli import build_parser

        parser = build_parser()
        commands = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))  # noqa: SLF001
        out = [nodes.literal_block(text=parser.format_help())]
        for name, command in commands.choices.items():
            section = nodes.section(ids=[f"fiberdesign-{name}"])
            section += nodes.title(text=f"fiberdesign {name}")
            section += nodes.literal_block(text=command.format_help())
            out.append(section)
        return out


def setup(app):
    app.add_directive("cli-help", CliHelp)
    return {"parallel_read_safe": True, "parallel_write_safe": True}
