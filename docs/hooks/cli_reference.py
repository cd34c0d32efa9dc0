"""mkdocs hook: the command-line reference, generated from the argparse parser.

``docs/reference/cli.md`` holds a marker line, ``<!-- cli-reference -->``; this hook replaces
it with one section per command of ``shapemetric.cli.build_parser()`` (``shapemetric <verb>
[<task>]``): its description, its usage line and tables of its arguments and options with
their help text. The help text is expanded by the parser's own help formatter, exactly as
``--help`` prints it (``%(default)s``, ``%(choices)s``, and the defaults that
``ArgumentDefaultsHelpFormatter`` appends), so the option text lives in the code only.

argparse has no public API for walking a parser; this uses ``parser._actions``,
``_SubParsersAction.choices`` (and its ``_choices_actions`` for the one-line help of each
sub-command, falling back on the sub-parser's description), and the formatter's
``_expand_help`` / ``_format_action_invocation``, which argparse itself uses for ``--help``.
"""

from __future__ import annotations

import argparse
import html
import re
import sys
from pathlib import Path

MARKER = "<!-- cli-reference -->"
#: usage lines are wrapped at this width, whatever the terminal building the site
USAGE_WIDTH = 88


def on_config(config, **kwargs):
    """Make ``src/`` importable when the package is not installed."""
    src = Path(config.config_file_path).resolve().parent / "src"
    if src.is_dir() and str(src) not in sys.path:
        sys.path.insert(0, str(src))
    return config


def on_page_markdown(markdown, page, config, files, **kwargs):
    if MARKER not in markdown:
        return markdown
    from shapemetric.cli import build_parser

    lines = [line for line in markdown.splitlines() if line.strip() == MARKER]
    if len(lines) != 1:
        raise ValueError(f"{page.file.src_path}: expected one line holding {MARKER}")
    return markdown.replace(MARKER, cli_markdown(build_parser()))


def cli_markdown(parser: argparse.ArgumentParser) -> str:
    """Markdown for ``parser`` and, depth first, every sub-command below it."""
    blocks: list[str] = []
    _command(parser, blocks, depth=0, summary=None)
    return "\n".join(blocks)


def _anchor(prog: str) -> str:
    return re.sub(r"[^a-z0-9]+", "-", prog.lower()).strip("-")


def _escape(text: str) -> str:
    """Plain help text as markdown: no emphasis, links, HTML or table breaks by accident."""
    text = html.escape(text, quote=False).replace("\\", "\\\\")
    text = re.sub(r"([`*_\[\]|#])", r"\\\1", text)
    return " ".join(text.split())


def _formatter(parser: argparse.ArgumentParser, width: int = USAGE_WIDTH):
    return parser.formatter_class(prog=parser.prog, width=width)


def _text(parser: argparse.ArgumentParser, text: str | None) -> str:
    """A description or epilog as argparse prints it (``%(prog)s`` filled in)."""
    if not text:
        return ""
    if "%(prog)" in text:
        text = text % {"prog": parser.prog}
    return _escape(text)


def _usage(parser: argparse.ArgumentParser) -> str:
    formatter = _formatter(parser)
    groups = getattr(parser, "_mutually_exclusive_groups", [])
    formatter.add_usage(parser.usage, parser._actions, groups, prefix="")
    return formatter.format_help().strip()


def _subcommands(parser: argparse.ArgumentParser):
    for action in parser._actions:
        if isinstance(action, argparse._SubParsersAction):
            helps = {
                choice.dest: choice.help for choice in getattr(action, "_choices_actions", [])
            }
            for name, sub in action.choices.items():
                yield name, sub, helps.get(name)


def _help(formatter, action: argparse.Action) -> str:
    if not action.help or action.help == argparse.SUPPRESS:
        return ""
    return _escape(formatter._expand_help(action))


def _table(rows: list[tuple[str, str]], header: tuple[str, str]) -> list[str]:
    lines = [f"| {header[0]} | {header[1]} |", "|---|---|"]
    lines += [f"| {left} | {right} |" for left, right in rows]
    return lines + [""]


def _command(parser, blocks: list[str], depth: int, summary: str | None) -> None:
    level = "#" * min(2 + max(depth - 1, 0), 6)
    anchor = _anchor(parser.prog)
    blocks.append(f"{level} `{parser.prog}` {{#{anchor}}}\n")
    description = _text(parser, parser.description) or (_escape(summary) if summary else "")
    if description:
        blocks.append(description + "\n")
    blocks.append("```text\n" + _usage(parser) + "\n```\n")

    formatter = _formatter(parser)
    positionals, optionals = [], []
    for action in parser._actions:
        if action.help == argparse.SUPPRESS or isinstance(
            action, (argparse._SubParsersAction, argparse._HelpAction)
        ):
            continue
        invocation = formatter._format_action_invocation(action)
        text = _help(formatter, action)
        if action.option_strings:
            if action.required:
                text = (text + " " if text else "") + "*Required.*"
            optionals.append((f"`{invocation}`", text))
        else:
            positionals.append((f"`{invocation}`", text))
    if positionals:
        blocks += _table(positionals, ("Argument", "Meaning"))
    if optionals:
        blocks += _table(optionals, ("Option", "Meaning"))

    subcommands = list(_subcommands(parser))
    if subcommands:
        rows = [
            (f"[`{name}`](#{_anchor(sub.prog)})", _escape(help_text or sub.description or ""))
            for name, sub, help_text in subcommands
        ]
        blocks += _table(rows, ("Command", "What it does"))
        for _, sub, help_text in subcommands:
            _command(sub, blocks, depth + 1, help_text)
    if parser.epilog:
        blocks.append(_text(parser, parser.epilog) + "\n")
