import json

import pytest

from herodb.errors import InvalidArgument
from ingest.config import IngestConfig, load_config


def test_defaults_are_the_papers():
    cfg = IngestConfig()
    assert cfg.floors.bin_size == 0.01 and cfg.floors.peak_window == 0.2
    assert (cfg.objects.merge_start, cfg.objects.merge_end, cfg.objects.merge_stages) == (0.9, 0.5, 5)
    assert cfg.objects.views_per_object == 10 and cfg.visibility.purify


def test_file_then_overrides(tmp_path):
    toml = tmp_path / "ingest.toml"
    toml.write_text('[floors]\npeak_ratio = 0.5\n[navigation]\nverifier = "vlm"\n')
    cfg = load_config(toml, ["floors.peak_ratio=0.7", "visibility.purify=false",
                             "rooms.wall_band=[0.1, 0.3]", "fusion.max_views=12"])
    assert cfg.floors.peak_ratio == 0.7 and cfg.navigation.verifier == "vlm"
    assert cfg.visibility.purify is False and cfg.rooms.wall_band == (0.1, 0.3)
    assert cfg.fusion.max_views == 12
    js = tmp_path / "ingest.json"
    js.write_text(json.dumps({"objects": {"min_points": 80}}))
    assert load_config(js).objects.min_points == 80
    assert IngestConfig().floors.peak_ratio != 0.7        # defaults untouched


@pytest.mark.parametrize("item, message", [
    ("floors.nope=1", "floors.nope"), ("nowhere.x=1", "nowhere"), ("floors.peak_ratio=abc", "expected float"),
    ("fusion.max_views=1.5", "expected int"), ("visibility.purify=1", "expected bool"), ("floors", "stage.param=value"),
])
def test_bad_overrides_name_the_field(item, message):
    with pytest.raises(InvalidArgument, match=message):
        load_config(overrides=[item])


def test_bad_files(tmp_path):
    with pytest.raises(InvalidArgument, match="not found"):
        load_config(tmp_path / "missing.toml")
    bad = tmp_path / "bad.toml"
    bad.write_text("[floors\n")
    with pytest.raises(InvalidArgument, match="bad.toml"):
        load_config(bad)
    bad.write_text("floors = 3\n")
    with pytest.raises(InvalidArgument, match="table of parameters"):
        load_config(bad)
