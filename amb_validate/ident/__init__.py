"""ident layer (see DESIGN.md)."""
