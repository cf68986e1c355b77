"""``sample_frames`` reads a video forward (seeking only across long gaps): the frames it
gives are the ones a frame-by-frame read gives at those indices, with or without the seeks.
And ``measure_lab(workers=2)`` gives the records a serial measurement gives, in order."""
from pathlib import Path

import numpy as np

from kgvision.io import _media, iter_frames, sample_frames

ROOT = Path(__file__).resolve().parents[3]
CLIP = ROOT / "sample_media" / "dem" / "bounce" / "dem_bounce_steel_350_1.mp4"


def test_sampled_frames_are_the_streamed_frames(monkeypatch):
    frames = list(iter_frames(CLIP))
    n = len(frames)
    assert n > 200                      # long enough for gaps between the sampled frames
    got, idx = sample_frames(CLIP, n=15, return_index=True)
    assert len(idx) == 15 and idx[0] == 0 and idx[-1] == n - 1
    for i, f in zip(idx, got):
        assert np.array_equal(f, frames[i])
    # a window as the bounce measurement asks for it, read forward from a seek
    got, idx = sample_frames(CLIP, n=21, start=117, stop=n, return_index=True)
    assert idx[0] == 117 and all(np.array_equal(f, frames[i]) for i, f in zip(idx, got))
    # every gap seeked (the path for long recordings): the same frames
    monkeypatch.setattr(_media, "_SEEK_GAP", 0)
    got2, idx2 = sample_frames(CLIP, n=21, start=117, stop=n, return_index=True)
    assert np.array_equal(idx2, idx) and np.array_equal(got2, got)


def test_frames_past_the_end_are_left_out():
    src = _media.open_media(CLIP)
    try:
        n = src.info.n_frames
        out = src.sample([n - 1, n, n + 5], True)
    finally:
        src.close()
    assert out[0] is not None and out[1] is None and out[2] is None


def test_measure_lab_in_workers_gives_the_serial_records(tmp_path):
    import shutil

    from kgvision.lab import measure_lab
    src, lab = ROOT / "sample_media" / "dem", tmp_path / "lab"
    runs = ("dem_bounce_steel_350_1", "dem_slope_transverse_1")
    rows = (src / "runs.csv").read_text().splitlines()
    keep = [rows[0]] + [r for r in rows[1:] if r.split(",")[0] in runs]
    lab.mkdir()
    (lab / "runs.csv").write_text("\n".join(keep) + "\n")
    for r in keep[1:]:
        media = r.split(",")[2]
        (lab / media).parent.mkdir(parents=True, exist_ok=True)
        shutil.copyfile(src / media, lab / media)
    one, two = measure_lab(lab), measure_lab(lab, workers=2)
    assert [r.run_id for r in two.records] == list(runs)
    assert one.table().equals(two.table())
    assert one.trajectories().equals(two.trajectories())
