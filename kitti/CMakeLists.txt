# Filled by its issue; see DESIGN.md §1.
