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
    assert {p.source_type for p in everything} == {"hdri"}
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


def test_camera_photos_are_split_by_place_and_typed(tmp_path):
    """``camera/`` rows (a ``camera_or_render`` column) are grouped by place: numbered shots
    of one place and the library's two halls together, whatever their repository; a
    panorama's source type comes from its folder and notes."""
    rows = ["file\trepo\trepo_license\tkind\tcamera_or_render\tnotes"]
    names = [
        "o__r__bma-0.jpg",
        "o__r__bma-1.jpg",
        "o__other__multires-library.jpg",
        "o__r__multires-6th-floor.jpg",
        *(f"o__r__place{chr(97 + i)}{chr(97 + j)}.jpg" for i in range(6) for j in range(6)),
    ]
    for name in names:
        (tmp_path / name).write_bytes(b"")
        rows.append(f"{name}\to/r\tMIT\tindoor\tcamera\t")
    (tmp_path / "SOURCES.tsv").write_text("\n".join(rows) + "\n")
    found = {p.path.name: p for p in datasets.real_panoramas(tmp_path)}
    assert found["o__r__bma-0.jpg"].group == found["o__r__bma-1.jpg"].group == "camera:bma"
    library = {found[n].group for n in names[2:4]}
    assert library == {"camera:multires-library"}
    assert {p.source_type for p in found.values()} == {"camera"}
    train, validation = datasets.split_real(list(found.values()))
    assert train and validation  # the hash rule puts places on both sides
    assert not {p.group for p in train} & {p.group for p in validation}

    panoramas = tmp_path / "panoramas"
    panoramas.mkdir()
    rows = ["file\trepo\trepo_license\tkind\tnotes"]
    for name, note in (("a.png", "SYNTHETIC photoreal render"), ("b.jpg", "Real photo")):
        (panoramas / name).write_bytes(b"")
        rows.append(f"{name}\tx/y\tMIT\tindoor\t{note}")
    (panoramas / "SOURCES.tsv").write_text("\n".join(rows) + "\n")
    typed = {p.path.name: p.source_type for p in datasets.real_panoramas(panoramas)}
    assert typed == {"a.png": "render", "b.jpg": "camera"}
