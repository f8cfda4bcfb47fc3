"""The builder: a scenario in, a Drake Diagram with named ports out."""
