"""The browser studio (viser): the only package that imports viser."""
