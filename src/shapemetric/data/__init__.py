"""Sample data shipped with the package (see ATTRIBUTION.md)."""

from pathlib import Path

#: the Stanford bunny, 1,839 vertices, public domain (npm package ``bunny``)
BUNNY = Path(__file__).with_name("bunny.ply")
#: a public-domain portrait (NASA), 512 x 512, for the face demo
ASTRONAUT = Path(__file__).with_name("astronaut.jpg")
