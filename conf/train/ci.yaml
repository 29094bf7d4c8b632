# owned by its stage's module; filled in as that module lands
