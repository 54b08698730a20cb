"""The calibration wizard: each letter usual, fast, slow, large and small, on the pad.

`CalibrationSession` is the plain state machine (which prompt is next,
what was written for each) and builds the `gesturelab.profile.UserProfile`;
`CalibrationWizard` is its view: prompts on a `PenPad` of the workbench's
size, a progress bar, redo and skip buttons, and a save button that writes
the profile (calibration, its inks, templates) with
`gesturelab.profile.save_profile`.
"""

from __future__ import annotations

import html
import os
from collections.abc import Sequence
from pathlib import Path

import ipywidgets as widgets

from ..calibration import USUAL, Calibration
from ..ink import Ink
from ..profile import UserProfile, save_profile
from .pad import PenPad

__all__ = ["CONDITIONS", "CalibrationSession", "CalibrationWizard", "default_profiles_root"]

#: The order each letter is asked in: the usual hand first, as a reference.
CONDITIONS = (USUAL, "fast", "slow", "large", "small")

_HINTS = {
    USUAL: "as you usually write it",
    "fast": "quickly",
    "slow": "slowly",
    "large": "large",
    "small": "small",
}


def default_profiles_root() -> Path:
    """``$GESTURELAB_PROFILES`` or ``~/.gesturelab/profiles``."""
    env = os.environ.get("GESTURELAB_PROFILES")
    return Path(env) if env else Path.home() / ".gesturelab" / "profiles"


class CalibrationSession:
    """Prompts and answers of one calibration, without widgets.

    Parameters
    ----------
    letters : sequence of str
        The letters to calibrate (the gesture library's).
    conditions : sequence of str
        Asked for each letter, in order.
    repeats : int
        How many times each (letter, condition) is asked.
    pad_size_px : (float, float)
        The pad the inks are written on; the live pad must match it.
    """

    def __init__(
        self,
        letters: Sequence[str],
        *,
        conditions: Sequence[str] = CONDITIONS,
        repeats: int = 1,
        pad_size_px: tuple[float, float] = (480.0, 360.0),
    ) -> None:
        letters = [str(x) for x in letters]
        if not letters or not all(len(x) == 1 and x.isalpha() for x in letters):
            raise ValueError(f"expected one or more single letters, got {letters!r}")
        if USUAL not in conditions:
            raise ValueError(f"conditions must include {USUAL!r}, got {list(conditions)}")
        if not (isinstance(repeats, int) and repeats >= 1):
            raise ValueError(f"repeats must be a positive integer, got {repeats!r}")
        self.pad_size_px = (float(pad_size_px[0]), float(pad_size_px[1]))
        self.prompts: list[tuple[str, str]] = [
            (letter, cond) for letter in letters for cond in conditions for _ in range(repeats)
        ]
        self.answers: list[Ink | None] = [None] * len(self.prompts)
        self.position = 0

    @property
    def done(self) -> bool:
        return self.position >= len(self.prompts)

    @property
    def current(self) -> tuple[str, str] | None:
        """(letter, condition) to write next, or None when every prompt was seen."""
        return None if self.done else self.prompts[self.position]

    @property
    def n_answered(self) -> int:
        return sum(a is not None for a in self.answers)

    def prompt_text(self) -> str:
        if self.done:
            return "calibration complete: save the profile"
        letter, cond = self.prompts[self.position]
        return f"write  {letter}  {_HINTS.get(cond, cond)}"

    def record(self, ink: Ink) -> None:
        """Take `ink` as the answer to the current prompt and move on."""
        if self.done:
            raise ValueError(f"all {len(self.prompts)} prompts are answered; nothing to record")
        if not isinstance(ink, Ink):
            raise TypeError(f"expected an Ink, got {type(ink).__name__}")
        if ink.pad_size_px is not None and tuple(ink.pad_size_px) != self.pad_size_px:
            raise ValueError(
                f"ink written on a {ink.pad_size_px} px pad; this calibration is on a "
                f"{self.pad_size_px} px pad"
            )
        letter, _cond = self.prompts[self.position]
        self.answers[self.position] = ink.with_label(letter)
        self.position += 1

    def skip(self) -> None:
        """Leave the current prompt unanswered."""
        if not self.done:
            self.position += 1

    def back(self) -> None:
        """Go back one prompt to write it again."""
        if self.position > 0:
            self.position -= 1
            self.answers[self.position] = None

    def labelled_inks(self) -> tuple[list[Ink], list[str]]:
        """The answered inks (labelled with their letter) and their conditions."""
        pairs = [(a, c) for a, (_l, c) in zip(self.answers, self.prompts, strict=True) if a]
        return [a for a, _ in pairs], [c for _, c in pairs]

    def profile(self, user: str) -> UserProfile:
        """Fit the calibration and make the profile.

        Every answered ink is also a recognition template for its letter:
        the writer's own hand, at every speed and size they will use.

        Raises
        ------
        ValueError
            If nothing was written, or the fit refuses the inks (say, every
            "large" was as small as the usual).
        """
        inks, conds = self.labelled_inks()
        if not inks:
            raise ValueError("no calibration letters written yet; nothing to fit")
        calibration = Calibration.fit(inks, conds, user=user)
        return UserProfile(
            user=user,
            calibration=calibration,
            calibration_inks=tuple(inks),
            calibration_conditions=tuple(conds),
            templates=tuple(inks),
            pad_size_px=self.pad_size_px,
        )


class CalibrationWizard(widgets.VBox):
    """Prompts a writer through a `CalibrationSession` on a pen pad.

    Parameters
    ----------
    letters : sequence of str
    user : str
        Profile name (editable in the widget).
    profiles_root : path, optional
        Where profiles are saved; `default_profiles_root` by default.
    pad_size_px : (int, int)
        Must be the workbench pad's size, since sizes are measured in pad
        pixels.
    conditions, repeats
        See `CalibrationSession`.
    """

    def __init__(
        self,
        letters: Sequence[str],
        *,
        user: str = "me",
        profiles_root: str | os.PathLike | None = None,
        pad_size_px: tuple[int, int] = (480, 360),
        conditions: Sequence[str] = CONDITIONS,
        repeats: int = 1,
    ) -> None:
        self.session = CalibrationSession(
            letters, conditions=conditions, repeats=repeats, pad_size_px=pad_size_px
        )
        self.profiles_root = Path(profiles_root) if profiles_root else default_profiles_root()
        self.pad = PenPad(width_px=int(pad_size_px[0]), height_px=int(pad_size_px[1]))
        self.pad.on_ink(self.handle_ink)
        self.prompt = widgets.HTML()
        self.progress = widgets.IntProgress(
            min=0, max=len(self.session.prompts), value=0, description="progress"
        )
        self.count = widgets.HTML()
        self.user = widgets.Text(
            value=user, description="user", layout=widgets.Layout(width="220px")
        )
        self.back_button = widgets.Button(description="redo previous", icon="undo")
        self.skip_button = widgets.Button(description="skip", icon="forward")
        self.save_button = widgets.Button(
            description="save profile", icon="save", button_style="success"
        )
        self.status = widgets.HTML()
        self.back_button.on_click(lambda _b: self.back())
        self.skip_button.on_click(lambda _b: self.skip())
        self.save_button.on_click(lambda _b: self.save())
        self.saved_to: Path | None = None
        self.last_profile: UserProfile | None = None
        super().__init__(
            children=[
                self.prompt,
                self.pad,
                widgets.HBox([self.progress, self.count]),
                widgets.HBox([self.back_button, self.skip_button]),
                widgets.HBox([self.user, self.save_button]),
                self.status,
            ]
        )
        self.add_class("gesturelab-wizard")
        self._refresh()

    def _refresh(self) -> None:
        s = self.session
        text = s.prompt_text()
        self.prompt.value = f"<div style='font-size:1.4em'>{html.escape(text)}</div>"
        self.pad.set_prompt(text)
        self.progress.value = s.position
        self.count.value = f"{s.position} / {len(s.prompts)} ({s.n_answered} written)"

    def handle_ink(self, ink: Ink) -> None:
        """A letter from the pad answers the current prompt."""
        if self.session.done:
            self.status.value = "every prompt is answered: save, or redo the previous one"
            return
        self.session.record(ink)
        self.status.value = ""
        self._refresh()

    def back(self) -> None:
        self.session.back()
        self.pad.clear_ink()
        self._refresh()

    def skip(self) -> None:
        self.session.skip()
        self._refresh()

    def save(self) -> Path | None:
        """Fit and save the profile; the folder, or None with the reason shown."""
        try:
            profile = self.session.profile(self.user.value)
            folder = save_profile(self.profiles_root, profile)
        except (ValueError, TypeError) as exc:
            self.status.value = f"<span style='color:#a33'>{html.escape(str(exc))}</span>"
            return None
        self.last_profile = profile
        self.saved_to = folder
        notes = "".join(f"<li>{html.escape(n)}</li>" for n in profile.calibration.notes)
        self.status.value = (
            f"saved profile <b>{html.escape(profile.user)}</b> in <code>{html.escape(str(folder))}"
            f"</code>" + (f"<ul>{notes}</ul>" if notes else "")
        )
        return folder
