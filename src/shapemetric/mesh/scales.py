"""Region radii of the chapter-3 descriptors (a leaf: no imports), shared by the descriptors
and the saliency settings so that the default lives once."""

#: region radii tau of the thesis, normalised units (radius 1)
THESIS_SCALES = (0.02, 0.04, 0.06, 0.08, 0.1)
