//! Reading and writing meshes: OBJ (tobj) and PLY, ASCII and binary (ply-rs-bw).
