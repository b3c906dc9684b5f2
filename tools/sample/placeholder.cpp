// Removed when the sample generator lands.
namespace sr::sample { int placeholder() { return 0; } }
