"""Object categories, benchmark splits and per-category step budgets.

The paper's categories are the 10 train + 9 test UMPNet categories evaluated by the 3D Implicit Transporter paper
(UMPNet's Switch, Toy and Bucket are not evaluated there; docs/paper_notes.md §5.3). The novel categories go beyond
them (docs/design.md §3.12): UMPNet's Switch and Bucket and PartNet-Mobility categories chosen for the part families
the 19 lack, in two fixed groups, ``val_novel`` (for choosing and tuning anything) and ``test_novel`` (never trained
or tuned on). Step budgets are UMPNet's ``step_num_dict`` (``test_quantitative.py``); an episode gets that many
direction steps plus the first step.
"""

from __future__ import annotations

TRAIN_CATEGORIES: tuple[str, ...] = (
    "Refrigerator",
    "FoldingChair",
    "Laptop",
    "Stapler",
    "TrashCan",
    "Microwave",
    "Toilet",
    "Window",
    "StorageFurniture",
    "Kettle",
)
TEST_CATEGORIES: tuple[str, ...] = (
    "Box",
    "Phone",
    "Dishwasher",
    "Safe",
    "Oven",
    "WashingMachine",
    "Table",
    "KitchenPot",
    "Door",
)
PAPER_CATEGORIES: tuple[str, ...] = TRAIN_CATEGORIES + TEST_CATEGORIES
# Novel categories by the part family they add (docs/design.md §3.12): small buttons and toggles (Remote, Switch,
# Toaster, Dispenser), caps and knobs turning about their own axis (Bottle, Faucet, Toaster, CoffeeMachine), thin
# swinging handles (Suitcase, Bucket), telescoping slides (Suitcase, Pen, USB, Display), flaps and covers with short
# ranges (Printer, Lighter, Display, USB), several movable parts with one target (Eyeglasses, Remote, Printer, Switch,
# Faucet, CoffeeMachine). Every family has members in both groups.
VAL_NOVEL_CATEGORIES: tuple[str, ...] = ("Bottle", "Remote", "Suitcase", "Printer", "Eyeglasses")
TEST_NOVEL_CATEGORIES: tuple[str, ...] = (
    "Switch",
    "Bucket",
    "Faucet",
    "Toaster",
    "Lighter",
    "USB",
    "Pen",
    "CoffeeMachine",
    "Dispenser",
    "Display",
)
NOVEL_CATEGORIES: tuple[str, ...] = VAL_NOVEL_CATEGORIES + TEST_NOVEL_CATEGORIES
ALL_CATEGORIES: tuple[str, ...] = PAPER_CATEGORIES + NOVEL_CATEGORIES
# Leave-categories-out model selection (docs/results.md, "Generalization to unseen categories"): train categories that a
# training run may hold out to choose among runs by their ACKD on categories they never trained on, without ever
# looking at a test category. One revolute door on a box (Microwave, like the test categories Oven, Safe,
# Dishwasher), one revolute lid (Kettle, like KitchenPot) and one mostly sliding sash (Window).
HOLDOUT_CATEGORIES: tuple[str, ...] = ("Microwave", "Window", "Kettle")  # in TRAIN_CATEGORIES order

# UMPNet test_quantitative.py step_num_dict (direction steps after the position step).
UMPNET_STEP_BUDGET: dict[str, int] = {
    "Refrigerator": 12,
    "FoldingChair": 8,
    "Laptop": 12,
    "Stapler": 15,
    "TrashCan": 9,
    "Microwave": 8,
    "Toilet": 7,
    "Window": 6,
    "StorageFurniture": 9,
    "Kettle": 3,
    "Box": 10,
    "Phone": 12,
    "Dishwasher": 10,
    "Safe": 10,
    "Oven": 9,
    "WashingMachine": 9,
    "Table": 7,
    "KitchenPot": 3,
    "Door": 10,
    "Switch": 7,
    "Bucket": 13,
    "Toy": 10,
}
# Categories UMPNet has no budget for (every novel one but Switch and Bucket) get UMPNet's median budget, 9 direction
# steps (the median of the 21 budgets above).
DEFAULT_STEP_BUDGET = 9

# Bundled procedural instances per category (in the spirit of UMPNet's split: train categories have train and
# novel test instances; test categories only test instances).
TRAIN_INSTANCES_PER_CATEGORY = 24
TEST_SEEN_INSTANCES_PER_CATEGORY = 6
TEST_UNSEEN_INSTANCES_PER_CATEGORY = 8
# Instances held out for perception validation (disjoint from train; the authors' overlapped: docs/paper_notes.md
# §6.2 B4).
VAL_INSTANCES_PER_CATEGORY = 2
NOVEL_INSTANCES_PER_CATEGORY = 8  # per novel category, in its group's split (as test_unseen's 8)

SPLITS: tuple[str, ...] = ("train", "val", "test_seen", "test_unseen", "val_novel", "test_novel")
TEST_SPLITS: tuple[str, ...] = ("test_seen", "test_unseen", "test_novel")
_GROUPS: dict[str, tuple[str, ...]] = {
    "train": TRAIN_CATEGORIES,
    "val": TRAIN_CATEGORIES,
    "test_seen": TRAIN_CATEGORIES,
    "test_unseen": TEST_CATEGORIES,
    "val_novel": VAL_NOVEL_CATEGORIES,
    "test_novel": TEST_NOVEL_CATEGORIES,
}


def check_training_split(split: object, what: str) -> None:
    """Refuse (``ValueError``, naming ``what``) data of a test split where training or validation data goes: a model
    that saw the test instances would be scored on them (docs/design.md §5.2)."""
    if split in TEST_SPLITS:
        raise ValueError(
            f"{what}: {split!r} is a test split; never train or validate on test instances (use train or val)"
        )


def step_budget(category: str) -> int:
    """Steps an episode of ``category`` may take: UMPNet's budget plus the first (suction) step."""
    return UMPNET_STEP_BUDGET.get(category, DEFAULT_STEP_BUDGET) + 1


def categories_for_split(split: str) -> tuple[str, ...]:
    """Categories of a split; raises ``ValueError`` listing the valid splits."""
    if split not in _GROUPS:
        raise ValueError(f"unknown split {split!r}; valid splits: {', '.join(SPLITS)}")
    return _GROUPS[split]


def evaluation_split(category: str) -> str:
    """The split a benchmark draws ``category``'s episodes from: ``test_seen`` for a train category, else its group's
    test split (``val_novel`` for a category of that group); a category of no group is novel (``test_novel``)."""
    if category in TRAIN_CATEGORIES:
        return "test_seen"
    if category in TEST_CATEGORIES:
        return "test_unseen"
    return "val_novel" if category in VAL_NOVEL_CATEGORIES else "test_novel"


def procedural_instance_ids(category: str, split: str) -> list[int]:
    """Instance ids of the bundled procedural assets for (category, split); disjoint across splits."""
    check_category(category)
    train_cat = category in TRAIN_CATEGORIES
    if split == "train":
        return list(range(TRAIN_INSTANCES_PER_CATEGORY)) if train_cat else []
    if split == "val":
        start = TRAIN_INSTANCES_PER_CATEGORY
        return list(range(start, start + VAL_INSTANCES_PER_CATEGORY)) if train_cat else []
    if split == "test_seen":
        start = TRAIN_INSTANCES_PER_CATEGORY + VAL_INSTANCES_PER_CATEGORY
        return list(range(start, start + TEST_SEEN_INSTANCES_PER_CATEGORY)) if train_cat else []
    if split == "test_unseen":
        return list(range(TEST_UNSEEN_INSTANCES_PER_CATEGORY)) if category in TEST_CATEGORIES else []
    if split in ("val_novel", "test_novel"):
        return list(range(NOVEL_INSTANCES_PER_CATEGORY)) if category in _GROUPS[split] else []
    raise ValueError(f"unknown split {split!r}; valid splits: {', '.join(SPLITS)}")


def check_categories(requested: list[str] | tuple[str, ...], valid: tuple[str, ...], where: str) -> list[str]:
    """``requested`` if every name is in ``valid``; otherwise ``ValueError`` naming the bad ones (with the right
    spelling of a wrong-case name) and listing the valid ones. A typo must never shrink a run silently."""
    bad = [c for c in requested if c not in valid]
    if bad:
        by_lower = {v.lower(): v for v in valid}
        hints = "".join(f" ({c!r}: did you mean {by_lower[c.lower()]!r}?)" for c in bad if c.lower() in by_lower)
        raise ValueError(
            f"unknown categor{'y' if len(bad) == 1 else 'ies'} {bad} for {where}{hints}; "
            f"valid categories: {', '.join(valid) or '(none)'}"
        )
    return list(requested)


def check_category(category: str) -> str:
    if category not in ALL_CATEGORIES:
        raise ValueError(f"unknown category {category!r}; valid categories: {', '.join(ALL_CATEGORIES)}")
    return category
