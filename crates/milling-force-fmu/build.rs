//! Turns `modelDescription.xml` (the one source of truth of MillingForce's interface) into
//! the Rust variable table `$OUT_DIR/model_description.rs` and links the unwinder
//! statically: see `fmi_build`.

fn main() {
    fmi_build::build_script();
}
