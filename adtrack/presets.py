"""Named tracker presets: data, not subclasses (paper Table III and the journal version).

=================  ========  ===========================  ==============  ==========
preset             enhancer  mask + target-focused filter  response fusion  constraint
=================  ========  ===========================  ==============  ==========
``bacf``           no        no                           --              --
``bacf_e``         yes       no                           --              --
``adtrack_e``      yes       yes                          plain sum       no
``adtrack_ew``     yes       yes                          weighted (0.02)  no
``adtrack``        yes       yes                          weighted (0.02)  yes (200)
``adtrack_allday`` auto      yes                          weighted (0.02)  yes (200)
``adtrack_rd``     yes       yes                          weighted (0.02)  yes (200)
=================  ========  ===========================  ==============  ==========

Table III of the paper names the columns "enhancer", "dual filters", "weighted
response" and "mutual constraint"; ``adtrack_e`` fuses the two responses with
equal weight, ``adtrack_ew`` with the weight psi, and only ``adtrack`` couples
the filters during training.  ``adtrack_allday`` is the journal's dark/bright
switch (``run_ADTrackplus`` of the authors' journal code): the sequence is
enhanced only when its first frame is dark (log-average luminance < 0.148),
the mask statistics come from a 0.75 x target box, and a bright sequence
switches to the journal's second parameter set.  ``adtrack_rd`` is ``adtrack`` with
this project's opt-in re-detection after a loss (:mod:`adtrack.redetect`; not in
the paper or its code).  ``adtrack_plus`` is ours, beyond the paper (not the journal's
"ADTrack+", which is ``adtrack_allday``): :class:`adtrack.plus.ADTrackPlus` with the
additions described and measured in ``docs/adtrack_plus.md``.
"""

from __future__ import annotations

from types import MappingProxyType

from adtrack.config import PlusConfig, TrackerConfig

_BASE = TrackerConfig()

PRESETS: MappingProxyType[str, TrackerConfig] = MappingProxyType(
    {
        "adtrack": _BASE,
        "adtrack_ew": TrackerConfig(coupling=0.0),
        "adtrack_e": TrackerConfig(coupling=0.0, response_weight=1.0),
        "bacf_e": TrackerConfig(target_filter=False, coupling=0.0, response_weight=0.0),
        "bacf": TrackerConfig(
            enhance="never", target_filter=False, coupling=0.0, response_weight=0.0
        ),
        "adtrack_rd": TrackerConfig(redetect=True),
        "adtrack_plus": TrackerConfig(
            plus=PlusConfig(dark_denoise_sigma=1.0),
            redetect=True,
            redetect_below=0.75,
            redetect_after=12,
            redetect_accept=0.8,
            scale_model_min_area=256.0,
        ),
        "adtrack_allday": TrackerConfig(
            enhance="auto",
            coupling=180.0,
            response_weight=0.01,
            scale_sigma_factor=0.51,
            mask_target_ratio=0.75,
            bright_overrides={
                "coupling": 280.0,
                "response_weight": 0.02,
                "learning_rate": 0.032,
                "scale_learning_rate": 0.016,
                "mask_target_ratio": 0.76,
                "output_sigma_factor": 0.058,
                "scale_sigma_factor": 0.5,
            },
        ),
    }
)
