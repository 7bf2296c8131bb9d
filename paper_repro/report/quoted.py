"""The numbers the paper's Table II reports, quoted verbatim (ATE RMSE in metres), and where they come from.

These appear only in columns marked as quoted; nothing the kit measures is ever taken from here.
"""

from __future__ import annotations

# Paper row label -> TUM sequence of the registry.
PAPER_ROWS = {
    "freiburg1_room": "fr1-room",
    "freiburg2_desk": "fr2-desk",
    "freiburg3_long_office_household": "fr3-office",
}

# Column -> {TUM sequence: ATE RMSE (m)} as printed in the paper's Table II.
QUOTED_ATE_RMSE_M: dict[str, dict[str, float]] = {
    "DVO SLAM": {"freiburg1_room": 0.043, "freiburg2_desk": 0.017, "freiburg3_long_office_household": 0.035},
    "RGB-D SLAM": {"freiburg1_room": 0.087, "freiburg2_desk": 0.039, "freiburg3_long_office_household": 0.032},
    "ORB-SLAM2": {"freiburg1_room": 0.047, "freiburg2_desk": 0.009, "freiburg3_long_office_household": 0.010},
    "Ours (paper)": {"freiburg1_room": 0.056, "freiburg2_desk": 0.008, "freiburg3_long_office_household": 0.010},
}

# The original source of each quoted column, and the mismatches we found checking the quoted numbers
# against the published tables (as reprinted in ORB-SLAM2's Table III, which collects all three systems on
# the TUM RGB-D benchmark). The original PDFs were not available offline when this was written.
QUOTED_SOURCES: dict[str, str] = {
    "DVO SLAM": "Kerl, Sturm, Cremers, 'Dense Visual SLAM for RGB-D Cameras', IROS 2013.",
    "RGB-D SLAM": "Endres, Hess, Sturm, Cremers, Burgard, '3-D Mapping With an RGB-D Camera', IEEE T-RO 30(1), 2014.",
    "ORB-SLAM2": "Mur-Artal, Tardos, 'ORB-SLAM2: an Open-Source SLAM System for Monocular, Stereo and RGB-D "
    "Cameras', IEEE T-RO 33(5), 2017.",
    "Ours (paper)": "The reproduced paper's own result (Table II).",
}

QUOTED_MISMATCHES: list[tuple[str, str, str]] = [
    (
        "DVO SLAM",
        "freiburg1_room",
        "Kerl et al. (2013) report 0.053 m on fr1/room (also listed as 0.053 m in Mur-Artal and Tardos 2017, "
        "Table III); the paper quotes 0.043 m.",
    ),
    (
        "RGB-D SLAM",
        "freiburg3_long_office_household",
        "We found no fr3/long_office_household figure in Endres et al. (2014), and Mur-Artal and Tardos (2017, "
        "Table III) list none for RGB-D SLAM; the source of 0.032 m is unknown.",
    ),
    (
        "RGB-D SLAM",
        "freiburg2_desk",
        "Mur-Artal and Tardos (2017, Table III) list 0.057 m for RGB-D SLAM on fr2/desk; the paper quotes "
        "0.039 m. Not re-checked against Endres et al. (2014) itself.",
    ),
]
