"""The run's report: panel.png's labels."""

from texfuse.report import panel_label


def test_panels_past_z_are_labelled_aa_ab():
    # a run with 20 inputs and 5 lights has 28 panels: they were labelled '{)', '|)' after 'z)'
    assert [panel_label(k) for k in (0, 1, 25, 26, 27, 51, 52, 701, 702)] == \
        ["a", "b", "z", "aa", "ab", "az", "ba", "zz", "aaa"]
