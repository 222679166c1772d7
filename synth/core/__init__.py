"""The mechanism as numbers: entities, design variables, constraint kinds, the layout of z and the
compiled residual and Jacobian."""
