"""The fixed splits of the real panoramas, on a collection written to a temporary folder."""

from __future__ import annotations

from service.evaluation import datasets


def test_the_training_folds_split_the_training_places_and_hold_no_validation_one(tmp_path):
    rows = ["file\tsource\tlicence\tkind"]
    for i in range(120):  # 60 places, two files each
        place = i // 2
        name = f"owner__repo__place{chr(97 + place % 26)}{chr(97 + place // 26)}_{i % 2}.jpg"
        (tmp_path / name).write_bytes(b"")
        rows.append(f"{name}\tsomewhere\tCC0\toutdoor")
    (tmp_path / "SOURCES.tsv").write_text("\n".join(rows) + "\n")
    everything = datasets.real_panoramas(tmp_path)
    train, validation = datasets.split_real(everything)
    folds = datasets.training_folds(tmp_path)
    assert list(folds) == ["fit", "selection"]
    assert sorted(p.path for p in folds["fit"] + folds["selection"]) == sorted(
        p.path for p in train
    )
    assert folds["fit"] and folds["selection"] and validation
    groups = [{p.group for p in fold} for fold in folds.values()]
    assert not groups[0] & groups[1]
    assert not (groups[0] | groups[1]) & {p.group for p in validation}
