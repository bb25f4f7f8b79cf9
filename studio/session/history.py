"""The Session's design and history: edits, undo/redo, autosave and saving by name."""

from __future__ import annotations

from collections.abc import Mapping
from pathlib import Path

from studio.design import GripperDesign, design_from_text, field_spec
from studio.errors import StudioError
from studio.session.state import Change, FieldValue, SessionState, changed_fields
from studio.session.store import DesignStore


class HistoryPart(SessionState):
    """Edits of the one current design, merged per slider drag, with undo, redo and autosave."""

    def set_field(self, name: str, value: FieldValue, *, merge_key: str | None = None) -> Change:
        """Set one field; see `apply`."""
        return self.apply({name: value}, merge_key=merge_key)

    def apply(self, changes: Mapping[str, FieldValue] | None = None, /, *, merge_key: str | None = None,
              **kwargs: FieldValue) -> Change:
        """Change fields at once; a bad value raises DesignError and keeps the previous design.

        Args:
            changes: field -> new value (merged with keyword arguments).
            merge_key: successive edits with the same key (one slider drag) make one undo step.

        Returns:
            The change; `fields` is empty when nothing changed.
        """
        updates = {**(changes or {}), **kwargs}
        for name in updates:
            field_spec(name)
        before = self._design
        after = before.replace(**updates)  # raises DesignError naming the field
        return self._commit(after, merge_key)

    def set_design(self, design: GripperDesign) -> Change:
        """Replace the whole design (loading a file); an undo step."""
        return self._commit(design, None)

    def _commit(self, after: GripperDesign, merge_key: str | None) -> Change:
        before = self._design
        fields = changed_fields(before, after)
        if not fields:
            return Change(before, after, ())
        if merge_key is None or merge_key != self._merge_key:
            self._undo.append(before)
        self._merge_key = merge_key
        self._redo.clear()
        self._design = after
        self._mark_dirty()
        return Change(before, after, fields)

    def attach_slot(self, slot: str, *, restore: bool) -> Change | None:
        """Autosave to `slot` from now on; with `restore`, start again from the design that slot holds.

        The restored design starts the history afresh (it is where the tab left off, not an edit).
        Returns the change when a design was restored, else None.
        """
        self.slot = DesignStore.check_slot(slot)
        if not restore:
            return None
        try:
            saved = self.store.load_autosave(self.slot)
        except StudioError as exc:
            self.notices.append(f"the autosaved design could not be restored: {exc}")
            return None
        if saved is None or saved == self._design:
            return None
        before, self._design = self._design, saved
        self._undo.clear()
        self._redo.clear()
        self._merge_key = None
        return Change(before, saved, changed_fields(before, saved))

    def end_merge(self) -> None:
        """End the current run of merged edits: the next edit is its own undo step (a slider release)."""
        self._merge_key = None

    def undo(self) -> Change | None:
        """Go back one edit (None when there is nothing to undo)."""
        if not self._undo:
            return None
        return self._step(self._undo, self._redo)

    def redo(self) -> Change | None:
        """Re-apply an undone edit (None when there is nothing to redo)."""
        if not self._redo:
            return None
        return self._step(self._redo, self._undo)

    def _step(self, source: list[GripperDesign], target: list[GripperDesign]) -> Change:
        before = self._design
        target.append(before)
        self._design = source.pop()
        self._merge_key = None
        self._mark_dirty()
        return Change(before, self._design, changed_fields(before, self._design))

    @property
    def can_undo(self) -> bool:
        return bool(self._undo)

    @property
    def can_redo(self) -> bool:
        return bool(self._redo)

    def reset(self) -> Change:
        """Back to the default design (an undo step)."""
        return self.set_design(GripperDesign())

    # ------------------------------------------------------------ saving

    def _mark_dirty(self) -> None:
        self._dirty = True
        if self.autosave_enabled:
            self.autosave_now()

    def mark_for_autosave(self) -> None:
        """The next `autosave_now()` writes the design even if it did not change (a new slot)."""
        self._dirty = True

    def autosave_now(self) -> bool:
        """Write the current design to the store's autosave if it changed; True when written."""
        if not self._dirty:
            return False
        self.store.autosave(self._design, self.slot)
        self._dirty = False
        return True

    def save_as(self, name: str) -> Path:
        """Save the current design under a name in the store."""
        return self.store.save(name, self._design)

    def load_named(self, name: str) -> Change:
        """Load a design saved by name (an undo step)."""
        return self.set_design(self.store.load(name))

    def saved_names(self) -> list[str]:
        return self.store.names()

    def load_design_text(self, text: str | bytes, fmt: str = "toml") -> Change:
        """Load a design from file contents (TOML or JSON), e.g. an uploaded design file.

        Raises:
            DesignError: whatever the contents (bad syntax, nesting, size, values), as `load_design`.
        """
        return self.set_design(design_from_text(text, fmt, source="uploaded design"))
