//! What the upper hierarchy of a PNT needs from a sector run: the committed records it
//! listens to, inputs applied between windows, and instants run on the whole model.
