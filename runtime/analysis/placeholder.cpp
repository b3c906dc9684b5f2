// Replaced by the significance stage.
namespace sr::analysis { int placeholder() { return 0; } }
