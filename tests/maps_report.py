"""The failure-map tests' shared step (test_area_maps, test_ibl_maps,
test_realtime_maps): the bench report written with one family's maps and
their figures, read back."""


def report_text(module, maps, tmp_path, keyword: str) -> str:
    """Write ``module``'s figures of ``maps`` under tmp_path/figures and a
    bench report with no rows whose only maps are ``maps`` (passed to
    report.write_report as ``keyword``); its text."""
    from shading.tools.bench import report
    module.all_figures(maps, str(tmp_path / "figures"))
    meta = {"mode": "tiny", "repeats": 1, "machine": "m", "mitsuba": "3.9.1", "variant": "v",
            "code_version": "c", "total_s": 0.0, "relmse_eps": 0.01, "flip": "f", "scenes": {},
            "missing": {}}
    path = report.write_report({"meta": meta, "rows": [], "references": {}}, {}, str(tmp_path),
                               "", 0.05, "flip", **{keyword: maps})
    with open(path) as f:
        return f.read()
