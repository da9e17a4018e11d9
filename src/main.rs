fn main() {
    println!("lightdepth");
}
