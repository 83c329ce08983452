//! The `facemorph` binary: a thin shell over the library's [`facemorph::cli`].

fn main() {
    std::process::exit(facemorph::cli::main());
}
