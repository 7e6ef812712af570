"""One builder per object category: random proportions, part counts and poses, in metres.

Each builder takes a numpy Generator and a :class:`~afford_logs.data.primitives.PartMesh` whose
part names come from :data:`afford_logs.data.shapes.SOURCE_PARTS`, and adds its pieces. Frames:
z up, front faces -y; the object is re-centred and put on z = 0 afterwards by ``make_shape``.
Size ranges follow common household objects (a mug 8-12 cm tall, a door 2 m, a table 70-78 cm).
"""

from __future__ import annotations

from afford_logs.data.categories.common import Builder
from afford_logs.data.categories.furniture import (
    build_bed,
    build_chair,
    build_dishwasher,
    build_door,
    build_faucet,
    build_microwave,
    build_refrigerator,
    build_storage_furniture,
    build_table,
    build_trash_can,
)
from afford_logs.data.categories.handheld import (
    build_bag,
    build_bottle,
    build_bowl,
    build_clock,
    build_display,
    build_earphone,
    build_hat,
    build_kettle,
    build_keyboard,
    build_knife,
    build_lamp,
    build_laptop,
    build_mug,
    build_pan,
    build_scissors,
    build_vase,
)

BUILDERS: dict[str, Builder] = {
    "mug": build_mug,
    "bottle": build_bottle,
    "bowl": build_bowl,
    "vase": build_vase,
    "knife": build_knife,
    "scissors": build_scissors,
    "chair": build_chair,
    "table": build_table,
    "bed": build_bed,
    "door": build_door,
    "faucet": build_faucet,
    "laptop": build_laptop,
    "display": build_display,
    "earphone": build_earphone,
    "hat": build_hat,
    "bag": build_bag,
    "refrigerator": build_refrigerator,
    "microwave": build_microwave,
    "dishwasher": build_dishwasher,
    "storage_furniture": build_storage_furniture,
    "trash_can": build_trash_can,
    "keyboard": build_keyboard,
    "clock": build_clock,
    "kettle": build_kettle,
    "lamp": build_lamp,
    "pan": build_pan,
}
"""category -> builder; the keys are :data:`afford_logs.data.shapes.SOURCE_CATEGORIES`."""
