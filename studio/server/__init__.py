"""The browser studio (viser): the only package that imports viser (this module does not, so the CLI
can read its options without it)."""

#: Scene lighting of `StudioApp(lighting=...)` and `studio serve --lighting`.
LIGHTING: tuple[str, ...] = ("full", "simple")
