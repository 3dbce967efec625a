"""The tiny setup the tests share: RTFNet-18 at 64x96 (BRIEF §9 small setups)."""

TINY = {"depth": 18, "dfm_groups": 8}
H, W = 64, 96
