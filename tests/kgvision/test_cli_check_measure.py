"""kg check / kg measure end to end on a small synthetic lab folder (kgvision.synth)."""
import shutil

import pandas as pd
import pytest

from pipelines.cli import main


@pytest.fixture(scope="module")
def lab(tmp_path_factory):
    from kgvision import synth

    root = tmp_path_factory.mktemp("lab")
    cam = synth.BounceCamera(width_px=160, height_px=300, plate_row_px=270.3, x_center_px=80,
                             mm_per_px=1.0, fps=300, blur_samples=2)
    runs = [synth.BounceRun("b_png", e=0.52, release_height_mm=150, media="png", camera=cam),
            synth.BounceRun("b_avi", e=0.46, release_height_mm=140, media="avi", camera=cam),
            synth.PileRun("p1", 25.0, 27.5),
            synth.ThrowRun("t_photo", media="photo", distance_mm=700.0),
            synth.ThrowRun("t_avi", media="avi", distance_mm=650.0),
            synth.SlopeRun("s1", mu=0.41)]
    truth = synth.write_lab(root, runs, seed=5)
    # a run that cannot be measured: the stalk never moves (the first frame, repeated)
    still = root / "bounce" / "still"
    still.mkdir()
    for i in range(40):
        shutil.copy(root / "bounce" / "b_png" / "frame_0.png", still / f"f{i}.png")
    with open(root / "runs.csv", "a") as fh:
        fh.write("still,bounce,bounce/still,steel,300,10.0,150" + "," * 7 + "\n")
    return root, truth.set_index("run_id")


def test_check_clean(lab, capsys):
    root, _ = lab
    assert main(["check", str(root)]) == 0
    assert "OK, 7 runs" in capsys.readouterr().out


def test_check_lists_every_problem(lab, tmp_path, capsys):
    root, _ = lab
    bad = tmp_path / "bad"
    shutil.copytree(root, bad)
    text = (bad / "runs.csv").read_text().splitlines()
    text[1] = text[1].replace(",10.0,", ",ten,")          # b_png: grid_mm not a number
    text[3] = text[3].replace("pile,", "piles,", 1)       # p1: unknown test
    text.append(text[6])                                  # duplicate run_id s1
    (bad / "runs.csv").write_text("\n".join(text) + "\n")
    (bad / "bounce" / "b_avi.avi").unlink()               # media not found
    assert main(["check", str(bad)]) == 2
    out = capsys.readouterr().out
    assert "4 problem(s)" in out
    assert "row 1, column 'grid_mm'" in out and "'ten' is not a number" in out
    assert "row 2, column 'media'" in out and "not found" in out
    assert "row 3, column 'test'" in out and "unknown test 'piles'" in out
    assert "row 8, column 'run_id'" in out and "duplicate run_id 's1'" in out
    # kg measure refuses the folder with the same list and exit status 2
    assert main(["measure", str(bad), "-o", str(tmp_path / "o"), "--no-progress"]) == 2
    assert "row 3, column 'test'" in capsys.readouterr().err


def test_measure_writes_everything(lab, tmp_path, capsys):
    root, truth = lab
    out = tmp_path / "out"
    rc = main(["measure", str(root), "-o", str(out), "--no-progress"])
    cap = capsys.readouterr()
    assert rc == 1                                        # one run failed, listed
    assert "still:" in cap.err and "measured 6 of 7 runs" in cap.out
    m = pd.read_csv(out / "measurements.csv").set_index("run_id")
    assert list(m.index) == ["b_png", "b_avi", "p1", "t_photo", "t_avi", "s1", "still"]
    assert m.loc["still", "flags"] == "failed" and isinstance(m.loc["still", "failure"], str)
    for rid in ("b_png", "b_avi"):
        assert abs(m.loc[rid, "H1_mm"] - truth.loc[rid, "H1_mm"]) < 1.5
        assert abs(m.loc[rid, "e"] - truth.loc[rid, "e"]) < 0.015
        assert m.loc[rid, "H1_mm_u"] > 0 and m.loc[rid, "surface"] == "steel"
    assert abs(m.loc["p1", "angle_deg"] - truth.loc["p1", "angle_deg"]) < 1.0
    for rid in ("t_photo", "t_avi"):
        assert abs(m.loc[rid, "distance_mm"] / truth.loc[rid, "distance_mm"] - 1) < 0.015
    assert abs(m.loc["t_avi", "launch_speed_mps"] / truth.loc["t_avi", "launch_speed_mps"]
               - 1) < 0.03
    assert m.loc["s1", "mu"] == pytest.approx(truth.loc["s1", "mu"], abs=1e-3)
    # one column per name: the measured angle keeps angle_deg, the runs.csv reading is
    # angle_deg_instrument (pandas would have renamed a duplicate to angle_deg.1)
    header = (out / "measurements.csv").read_text().splitlines()[0].split(",")
    assert len(header) == len(set(header)) and "angle_deg.1" not in m.columns
    assert m.loc["s1", "angle_deg_instrument"] == pytest.approx(truth.loc["s1", "angle_deg"],
                                                                abs=0.01)
    assert m.loc["s1", "angle_deg"] == pytest.approx(truth.loc["s1", "angle_deg"], abs=0.01)
    assert pd.isna(m.loc["p1", "angle_deg_instrument"])
    f = pd.read_csv(out / "failures.csv")
    assert list(f.run_id) == ["still"]
    tr = pd.read_csv(out / "trajectories.csv")
    b = tr[tr.run_id == "b_png"]
    assert b.height_mm.max() == pytest.approx(m.loc["b_png", "H0_mm"], abs=1.0)
    assert tr[tr.run_id == "t_avi"][["x_mm", "y_mm", "t_s"]].notna().all().all()
    s = pd.read_csv(out / "summary.csv")
    row = s[(s.test == "bounce") & (s.quantity == "e")]
    assert set(row.condition) == {"surface=steel;release_height_mm=150",
                                  "surface=steel;release_height_mm=140"}
    pngs = sorted(p.stem for p in (out / "overlays").glob("*.png"))
    assert pngs == sorted(m.index)
    # the numbers are beside (bounce) or below (throw) the view, never over the track
    import cv2
    ov = cv2.imread(str(out / "overlays" / "b_png.png"))
    frame = cv2.imread(str(root / "bounce" / "b_png" / "frame_0.png"))
    assert ov.shape[0] == frame.shape[0] and ov.shape[1] > frame.shape[1] + 200
    top = ov[:40, :frame.shape[1]].astype(int)
    assert abs(top.mean() - frame[:40].astype(int).mean()) < 3   # no text box on the view


def test_help_shows_examples(capsys):
    for cmd in ("check", "measure"):
        with pytest.raises(SystemExit):
            main([cmd, "--help"])
        assert f"kg {cmd} sample_media" in capsys.readouterr().out
