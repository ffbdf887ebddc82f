"""`usdretarget check` on a shot that has not run yet: the model layer a graph will write (an ``output_file`` input
such as ``Train.inputs:modelPath``) does not exist, which is not an unresolvable reference; any other missing
asset still is."""

from sample_shot import copy_sample_shot

from usdretarget.usd.check import check_file


def test_fresh_sample_shot_has_no_issues(tmp_path):
    shot = copy_sample_shot(tmp_path / "shot")
    assert not (shot.parent / "shot_model.usdc").exists()
    assert check_file(shot) == []


def test_a_missing_referenced_asset_is_still_reported(tmp_path):
    shot = copy_sample_shot(tmp_path / "shot")
    character = shot.parent / "character.usda"
    text = character.read_text(encoding="utf-8")
    head, sep, rest = text.partition("\n(\n")
    assert sep
    character.write_text(head + sep + "    subLayers = [@./missing_extra.usda@]\n" + rest, encoding="utf-8")
    codes = {i.code for i in check_file(shot)}
    assert codes & {"usdretarget:UnreadableLayer", "usdUtilsValidators:MissingReferenceValidator.UnresolvableDependency"}
