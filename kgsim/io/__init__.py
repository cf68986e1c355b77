"""Output for ParaView (legacy VTK) and checkpoint/restart (npz)."""
