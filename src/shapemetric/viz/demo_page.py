"""The demo's index page: every picture ``make demo`` made, each with a line on what it is.

python -m shapemetric.viz.demo_page demo-output
"""

from __future__ import annotations

import html
import sys
from pathlib import Path

#: (file in the demo folder, what it shows), in page order; missing files are left out
PICTURES = (
    ("bunny_saliency.png", "Chapter-3 saliency of the bundled bunny (four views)."),
    (
        "bunny_learned_saliency.png",
        "Learned saliency (chapter 4) of the same bunny.",
    ),
    (
        "astronaut_before_after.png",
        "A public-domain portrait (NASA) before and after beautification with the bundled "
        "face prior.",
    ),
    ("human_samples.png", "Bodies drawn from the bundled shape prior."),
    (
        "human_posed.png",
        "Two of those bodies posed with poses drawn from the bundled pose prior (anny's "
        "skinning), from the front and from the side.",
    ),
    (
        "bunny_view.png",
        "The bunny from the view that shows the most saliency (shapemetric viewpoint).",
    ),
    (
        "posed_match.png",
        "A dense match between the two posed bodies (spectral embeddings), shown as colour "
        "transfer: each target vertex takes the colour of the source vertex it is matched to.",
    ),
)


#: (interactive page in the demo folder, what it shows): linked from the page when present
VIEWS = (
    ("bunny_saliency_view.html", "Turn the bunny's saliency around in 3D (shapemetric view)."),
    ("posed_match_view.html", "Turn the posed match around in 3D; pick a vertex on either body."),
    (
        "bunny_simplified_view.html",
        "The bunny simplified to a fifth of its faces, its salient regions kept "
        "(shapemetric simplify).",
    ),
)


def before_after(before: str | Path, after: str | Path, out: str | Path) -> None:
    """Write a PNG with ``before`` and ``after`` side by side (same size photos)."""
    from PIL import Image

    from shapemetric.files import atomic_path

    left, right = Image.open(before).convert("RGB"), Image.open(after).convert("RGB")
    sheet = Image.new("RGB", (left.width + right.width, max(left.height, right.height)), "white")
    sheet.paste(left, (0, 0))
    sheet.paste(right, (left.width, 0))
    with atomic_path(out) as temporary:
        sheet.save(temporary, format="PNG")


def write_index(folder: str | Path) -> Path:
    """Write ``folder/index.html`` showing the demo's pictures that exist; returns its path."""
    from shapemetric.files import atomic_path

    folder = Path(folder)
    items = [
        f'<figure><img src="{html.escape(name)}" alt="{html.escape(text)}">'
        f"<figcaption>{html.escape(text)}</figcaption></figure>"
        for name, text in PICTURES
        if (folder / name).is_file()
    ]
    items += [
        f'<p><a href="{html.escape(name)}">{html.escape(text)}</a></p>'
        for name, text in VIEWS
        if (folder / name).is_file()
    ]
    page = (
        "<!doctype html><html lang=en><meta charset=utf-8><title>shapemetric demo</title>"
        "<style>body{font-family:sans-serif;max-width:1100px;margin:2em auto}"
        "img{max-width:100%}figure{margin:0 0 2em}</style>"
        "<h1>shapemetric demo</h1>" + "".join(items) + "</html>\n"
    )
    out = folder / "index.html"
    with atomic_path(out) as temporary:
        temporary.write_text(page)
    return out


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if len(args) != 1:
        print("usage: python -m shapemetric.viz.demo_page DEMO_FOLDER", file=sys.stderr)
        return 2
    folder = Path(args[0])
    if (folder / "astronaut_beautified.jpg").is_file():
        from shapemetric.data import ASTRONAUT

        before_after(
            ASTRONAUT, folder / "astronaut_beautified.jpg", folder / "astronaut_before_after.png"
        )
    print(f"open {write_index(folder)}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
