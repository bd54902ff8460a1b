"""``pft experiment loops``: CW against CCW loops with the GMM baseline, over seeds, through the
real CLI (small sets so that it runs in seconds; the full run is 5 seeds of 30 + 20)."""

import json
import re

from pft.cli import main


def test_loops_over_seeds_prints_pft_and_gmm(tmp_path, capsys):
    out = tmp_path / "loops"
    argv = ["experiment", "loops", "--seeds", "0", "1", "--n-train", "12", "--n-test", "3"]
    assert main([*argv, "--workers", "1", "--quiet", "--out", str(out)]) == 0
    text = capsys.readouterr().out
    assert text.startswith("loops: seeds 0, 1, 12 training and 3 test demonstrations")
    assert "PFT" in text and "GMM" in text and "Loop CW" in text and "Loop CCW" in text
    runs = [json.loads((out / f"seed{s}" / "loops.json").read_text()) for s in (0, 1)]
    pooled = json.loads((out / "loops_seeds.json").read_text())
    assert pooled["seeds"] == [0, 1]
    for method in ("pft", "gmm"):
        counts = [[sum(r[method]["counts"][i][j] for r in runs) for j in range(2)]
                  for i in range(2)]  # fmt: skip
        assert pooled[method]["counts"] == counts
        assert sum(map(sum, counts)) + sum(pooled[method]["rejected"]) == 12
        total = sum(counts[i][i] for i in range(2))
        assert f"{method.upper()}: {total}/12 correct" in text
    # one row per seed, PFT then GMM
    for r in runs:
        p = sum(r["pft"]["counts"][i][i] for i in range(2))
        g = sum(r["gmm"]["counts"][i][i] for i in range(2))
        row = re.search(rf"^\s+{r['seed']} \|\s+{p}/6\s+[0-9.]+ \|\s+{g}/6\s+[0-9.]+$", text, re.M)
        assert row is not None, text
    # the loops are told apart: the bin's frame is chosen on the carry with 12 demonstrations
    assert pooled["pft"]["accuracy"] >= 11 / 12
    assert "wrote " + str(out / "loops_seeds.json") in text


def test_loops_rejects_repeated_seeds(capsys):
    assert main(["experiment", "loops", "--seeds", "0", "0", "--quiet"]) == 2
    assert "different seeds, got [0, 0]" in capsys.readouterr().err
