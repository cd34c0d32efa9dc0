"""Progress listeners: every bar inside ``reporting`` tells its fraction, shown or not."""

from shapemetric.progress import progress_bar, reporting


def test_a_listener_hears_each_bars_stage_and_fraction_and_only_inside_its_context():
    heard = []
    with reporting(lambda stage, fraction: heard.append((stage, fraction))):
        with progress_bar(8, "descriptors", False) as bar:
            bar.update(2)
            bar.update(6)
        with progress_bar(4, "draws", False) as bar:
            bar.update(5)  # more than the total: the fraction stops at 1
    with progress_bar(3, "after", False) as bar:
        bar.update(1)
    assert heard == [
        ("descriptors", 0.0),
        ("descriptors", 0.25),
        ("descriptors", 1.0),
        ("descriptors", None),  # closed: the stage is over
        ("draws", 0.0),
        ("draws", 1.0),
        ("draws", None),
    ]


def test_a_bar_without_a_total_reports_its_start_only():
    heard = []
    with reporting(lambda stage, fraction: heard.append((stage, fraction))):
        with progress_bar(None, "reading", False) as bar:
            bar.update(3)
    assert heard == [("reading", 0.0), ("reading", None)]
