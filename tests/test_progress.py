"""The plugins' progress bars (a probe bake) follow the command line's
--no-progress and the API's progress=False (shading.progress)."""
import io

from shading import progress


def _shown(**kw):
    out = io.StringIO()
    with progress.bar(total=3, file=out, **kw) as b:
        b.update(3)
    return out.getvalue()


def test_the_switch_and_its_scopes():
    assert progress.enabled()
    with progress.disabled():
        assert not progress.enabled() and _shown() == ""
    assert progress.enabled()

    @progress.follows_argument
    def work(progress=True):
        return enabled_inside()

    def enabled_inside():
        return progress.enabled()
    assert work() and work(progress=True) and not work(progress=False)
    assert progress.enabled()


def test_no_progress_on_the_command_line_and_restored_after(monkeypatch, tmp_path):
    """render --no-progress switches the plugins' bars off for the command
    (here one that fails at once, on a scene that does not exist) and
    back on after it, even when it fails."""
    from shading.cli import main
    calls = []
    real = progress.set_enabled
    monkeypatch.setattr(progress, "set_enabled", lambda on: (calls.append(on), real(on)))
    assert main(["render", str(tmp_path / "missing.xml"), "--no-progress"]) != 0
    assert calls == [False, True] and progress.enabled()
    calls.clear()
    assert main(["render", str(tmp_path / "missing.xml")]) != 0
    assert False not in calls and progress.enabled()
