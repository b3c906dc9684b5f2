#include "runtime/analysis/cascade.h"

#include <algorithm>
#include <cctype>
#include <cerrno>
#include <cfloat>
#include <charconv>
#include <cmath>
#include <cstdio>
#include <cstdlib>
#include <cstring>

namespace sr::analysis {
namespace {

// ---------------------------------------------------------------------------
// A small XML reader for OpenCV's FileStorage files: elements, attributes
// (skipped), text, comments, the <?xml?> prolog and a DOCTYPE. No entities, no
// CDATA: OpenCV writes neither in a cascade. The whole document becomes a tree
// of nodes indexing into the text.

struct XmlNode {
  std::string_view name;
  size_t offset = 0;              // of the '<' that opens the element (for line numbers)
  size_t content_begin = 0, content_end = 0;
  int first_child = -1, last_child = -1, next_sibling = -1;
  bool has_markup = false;        // a child element or a comment inside the content
};

class XmlDoc {
 public:
  Status parse(std::string_view xml, std::string_view name);
  int root() const { return nodes_.empty() ? -1 : 0; }
  const XmlNode& node(int i) const { return nodes_[i]; }
  int child(int parent, std::string_view name) const {
    for (int c = nodes_[parent].first_child; c >= 0; c = nodes_[c].next_sibling)
      if (nodes_[c].name == name) return c;
    return -1;
  }
  int count_children(int parent) const {
    int n = 0;
    for (int c = nodes_[parent].first_child; c >= 0; c = nodes_[c].next_sibling) ++n;
    return n;
  }
  std::string_view content(int i) const {
    const XmlNode& n = nodes_[i];
    return xml_.substr(n.content_begin, n.content_end - n.content_begin);
  }
  int line_of(size_t offset) const {
    return 1 + static_cast<int>(std::count(xml_.begin(), xml_.begin() + std::min(offset, xml_.size()), '\n'));
  }
  int line(int i) const { return line_of(nodes_[i].offset); }

 private:
  Status error_at(size_t offset, const std::string& what) const {
    return invalid_argument(std::string(name_) + ": malformed XML at line " + std::to_string(line_of(offset)) + ": " +
                            what);
  }
  std::string_view xml_, name_;
  std::vector<XmlNode> nodes_;
};

bool is_name_start(char c) { return std::isalpha(static_cast<unsigned char>(c)) || c == '_' || c == ':'; }
bool is_name_char(char c) {
  return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == ':' || c == '-' || c == '.';
}
bool is_space(char c) { return c == ' ' || c == '\t' || c == '\n' || c == '\r'; }

Status XmlDoc::parse(std::string_view xml, std::string_view name) {
  xml_ = xml;
  name_ = name;
  nodes_.clear();
  // Depth is bounded so a hostile file cannot make the tree absurd; a cascade
  // is 6 levels deep.
  constexpr size_t kMaxDepth = 64;
  std::vector<int> stack;
  size_t p = 0;
  const size_t n = xml.size();
  bool seen_root = false;
  while (p < n) {
    if (xml[p] != '<') {
      const size_t next = xml.find('<', p);
      const size_t end = next == std::string_view::npos ? n : next;
      if (stack.empty()) {
        for (size_t i = p; i < end; ++i)
          if (!is_space(xml[i])) return error_at(i, "text outside of any element");
      }
      p = end;
      continue;
    }
    if (xml.compare(p, 4, "<!--") == 0) {
      const size_t e = xml.find("-->", p + 4);
      if (e == std::string_view::npos) return error_at(p, "unterminated comment");
      if (!stack.empty()) nodes_[stack.back()].has_markup = true;
      p = e + 3;
      continue;
    }
    if (xml.compare(p, 2, "<?") == 0) {
      const size_t e = xml.find("?>", p + 2);
      if (e == std::string_view::npos) return error_at(p, "unterminated <? ?>");
      p = e + 2;
      continue;
    }
    if (xml.compare(p, 2, "<!") == 0) {
      const size_t e = xml.find('>', p + 2);
      if (e == std::string_view::npos) return error_at(p, "unterminated <!");
      p = e + 1;
      continue;
    }
    if (xml.compare(p, 2, "</") == 0) {
      size_t q = p + 2;
      const size_t s = q;
      while (q < n && is_name_char(xml[q])) ++q;
      const std::string_view closing = xml.substr(s, q - s);
      while (q < n && is_space(xml[q])) ++q;
      if (q >= n || xml[q] != '>') return error_at(p, "bad closing tag");
      if (stack.empty()) return error_at(p, "closing tag </" + std::string(closing) + "> without an open element");
      XmlNode& open = nodes_[stack.back()];
      if (open.name != closing)
        return error_at(p, "</" + std::string(closing) + "> closes <" + std::string(open.name) + "> (opened at line " +
                               std::to_string(line_of(open.offset)) + ")");
      open.content_end = p;
      stack.pop_back();
      p = q + 1;
      continue;
    }
    // An opening tag.
    size_t q = p + 1;
    if (q >= n || !is_name_start(xml[q])) return error_at(p, "bad tag");
    const size_t s = q;
    while (q < n && is_name_char(xml[q])) ++q;
    XmlNode node;
    node.name = xml.substr(s, q - s);
    node.offset = p;
    // Attributes: name="value" or name='value', skipped.
    bool self_closing = false;
    for (;;) {
      while (q < n && is_space(xml[q])) ++q;
      if (q >= n) return error_at(p, "unterminated tag <" + std::string(node.name) + ">");
      if (xml[q] == '>') {
        ++q;
        break;
      }
      if (xml[q] == '/' && q + 1 < n && xml[q + 1] == '>') {
        self_closing = true;
        q += 2;
        break;
      }
      if (!is_name_start(xml[q])) return error_at(q, "bad attribute in <" + std::string(node.name) + ">");
      while (q < n && is_name_char(xml[q])) ++q;
      while (q < n && is_space(xml[q])) ++q;
      if (q >= n || xml[q] != '=') return error_at(q, "attribute without a value in <" + std::string(node.name) + ">");
      ++q;
      while (q < n && is_space(xml[q])) ++q;
      if (q >= n || (xml[q] != '"' && xml[q] != '\'')) return error_at(q, "unquoted attribute value");
      const size_t e = xml.find(xml[q], q + 1);
      if (e == std::string_view::npos) return error_at(q, "unterminated attribute value");
      q = e + 1;
    }
    if (stack.empty()) {
      if (seen_root) return error_at(p, "a second root element <" + std::string(node.name) + ">");
      seen_root = true;
    } else if (stack.size() >= kMaxDepth) {
      return error_at(p, "elements nested deeper than " + std::to_string(kMaxDepth));
    }
    node.content_begin = node.content_end = q;
    const int index = static_cast<int>(nodes_.size());
    if (!stack.empty()) {
      XmlNode& parent = nodes_[stack.back()];
      parent.has_markup = true;
      if (parent.last_child >= 0)
        nodes_[parent.last_child].next_sibling = index;
      else
        parent.first_child = index;
      parent.last_child = index;
    }
    nodes_.push_back(node);
    if (!self_closing) stack.push_back(index);
    p = q;
  }
  if (!stack.empty()) {
    const XmlNode& open = nodes_[stack.back()];
    return error_at(n, "<" + std::string(open.name) + "> opened at line " + std::to_string(line_of(open.offset)) +
                           " is never closed");
  }
  if (nodes_.empty()) return error_at(0, "no element");
  return Status::ok();
}

// Whitespace-separated numbers of a leaf element, parsed without the C
// locale's decimal separator (std::from_chars).
class NumberReader {
 public:
  explicit NumberReader(std::string_view text) : text_(text) {}
  // false at the end of the text; *ok false on a token that is no number.
  bool next_token(std::string_view* token) {
    while (p_ < text_.size() && is_space(text_[p_])) ++p_;
    if (p_ >= text_.size()) return false;
    const size_t s = p_;
    while (p_ < text_.size() && !is_space(text_[p_])) ++p_;
    *token = text_.substr(s, p_ - s);
    return true;
  }
  static bool to_double(std::string_view t, double* v) {
    if (!t.empty() && t[0] == '+') t.remove_prefix(1);
    const auto r = std::from_chars(t.data(), t.data() + t.size(), *v);
    return r.ec == std::errc() && r.ptr == t.data() + t.size() && std::isfinite(*v);
  }
  static bool to_int(std::string_view t, int64_t* v) {
    if (!t.empty() && t[0] == '+') t.remove_prefix(1);
    const auto r = std::from_chars(t.data(), t.data() + t.size(), *v);
    return r.ec == std::errc() && r.ptr == t.data() + t.size();
  }

 private:
  std::string_view text_;
  size_t p_ = 0;
};

// "<name>", built by appending (GCC 12 warns wrongly about "<" + std::string at -O3).
std::string tag(std::string_view name) {
  std::string s;
  s.reserve(name.size() + 2);
  s += '<';
  s += name;
  s += '>';
  return s;
}

std::string_view trim(std::string_view s) {
  while (!s.empty() && is_space(s.front())) s.remove_prefix(1);
  while (!s.empty() && is_space(s.back())) s.remove_suffix(1);
  return s;
}

// Reads the cascade element of a parsed document.
class CascadeReader {
 public:
  CascadeReader(const XmlDoc& doc, std::string_view name) : doc_(doc), name_(name) {}
  Status read(Cascade* out);

 private:
  Status err(int node, const std::string& what) const {
    return invalid_argument(std::string(name_) + ": " + what + " (line " + std::to_string(doc_.line(node)) + ")");
  }
  Status need(int parent, std::string_view child, int* out) const {
    *out = doc_.child(parent, child);
    if (*out < 0)
      return err(parent, tag(doc_.node(parent).name) + " has no " + tag(child));
    return Status::ok();
  }
  Status leaf_text(int node, std::string_view* text) const {
    if (doc_.node(node).has_markup)
      return err(node, tag(doc_.node(node).name) + " should hold only text");
    *text = doc_.content(node);
    return Status::ok();
  }
  Status read_int(int node, int64_t lo, int64_t hi, int* v) const {
    std::string_view t;
    SR_RETURN_IF_ERROR(leaf_text(node, &t));
    int64_t x = 0;
    if (!NumberReader::to_int(trim(t), &x) || x < lo || x > hi)
      return err(node, tag(doc_.node(node).name) + " is '" + std::string(trim(t)) +
                           "', not an integer in [" + std::to_string(lo) + ", " + std::to_string(hi) + "]");
    *v = static_cast<int>(x);
    return Status::ok();
  }
  Status read_double(int node, double* v) const {
    std::string_view t;
    SR_RETURN_IF_ERROR(leaf_text(node, &t));
    if (!NumberReader::to_double(trim(t), v))
      return err(node, tag(doc_.node(node).name) + " is '" + std::string(trim(t)) + "', not a number");
    return Status::ok();
  }
  // All numbers of a leaf as doubles; ints are checked by the caller.
  Status read_numbers(int node, std::vector<double>* v) const {
    std::string_view t;
    SR_RETURN_IF_ERROR(leaf_text(node, &t));
    v->clear();
    NumberReader r(t);
    std::string_view token;
    while (r.next_token(&token)) {
      double x = 0;
      if (!NumberReader::to_double(token, &x))
        return err(node, tag(doc_.node(node).name) + " holds '" + std::string(token) + "', not a number");
      v->push_back(x);
    }
    return Status::ok();
  }
  static bool is_int(double x, int64_t lo, int64_t hi) {
    return x == std::floor(x) && x >= static_cast<double>(lo) && x <= static_cast<double>(hi);
  }
  Status read_features(int features, Cascade* c);

  const XmlDoc& doc_;
  std::string_view name_;
};

Status CascadeReader::read(Cascade* out) {
  const int root = doc_.root();
  if (doc_.node(root).name != "opencv_storage")
    return err(root, "the root element is <" + std::string(doc_.node(root).name) +
                         ">, not <opencv_storage>: not an OpenCV cascade file");
  // OpenCV reads the first top-level node, whatever its name ("cascade" in
  // every file it ships).
  const int top = doc_.node(root).first_child;
  if (top < 0) return err(root, "<opencv_storage> is empty");
  const std::string top_name(doc_.node(top).name);
  if (doc_.child(top, "stageType") < 0) {
    if (doc_.child(top, "size") >= 0 && doc_.child(top, "stages") >= 0)
      return unsupported(std::string(name_) + ": <" + top_name +
                         "> is an old-format (haarcascade, <size>/<trees>) cascade; only the new format "
                         "(<stageType>, <featureType>, <stages>, <features>) is read");
    return err(top, "<" + top_name + "> has no <stageType>: not a cascade");
  }
  Cascade c;
  int node = 0;
  std::string_view t;
  SR_RETURN_IF_ERROR(need(top, "stageType", &node));
  SR_RETURN_IF_ERROR(leaf_text(node, &t));
  if (trim(t) != "BOOST")
    return unsupported(std::string(name_) + ": stageType '" + std::string(trim(t)) + "' (only BOOST is supported)");
  SR_RETURN_IF_ERROR(need(top, "featureType", &node));
  SR_RETURN_IF_ERROR(leaf_text(node, &t));
  if (trim(t) == "HAAR") {
    c.type = CascadeFeatureType::kHaar;
  } else if (trim(t) == "LBP") {
    c.type = CascadeFeatureType::kLbp;
  } else if (trim(t) == "HOG") {
    return unsupported(std::string(name_) + ": HOG cascades are not supported (OpenCV 4 refuses them too)");
  } else {
    return err(node, "featureType '" + std::string(trim(t)) + "' is not HAAR or LBP");
  }
  constexpr int kMaxWindow = 1024;
  SR_RETURN_IF_ERROR(need(top, "width", &node));
  SR_RETURN_IF_ERROR(read_int(node, 1, kMaxWindow, &c.window_w));
  SR_RETURN_IF_ERROR(need(top, "height", &node));
  SR_RETURN_IF_ERROR(read_int(node, 1, kMaxWindow, &c.window_h));
  if (c.type == CascadeFeatureType::kHaar && (c.window_w < 3 || c.window_h < 3))
    return err(top, "a HAAR window must be at least 3x3 (its variance is taken 1 pixel inside)");

  int params = 0;
  SR_RETURN_IF_ERROR(need(top, "featureParams", &params));
  int categories = 0;
  if (const int mc = doc_.child(params, "maxCatCount"); mc >= 0) SR_RETURN_IF_ERROR(read_int(mc, 0, 1 << 16, &categories));
  if (c.type == CascadeFeatureType::kHaar && categories != 0)
    return unsupported(std::string(name_) + ": a HAAR cascade with maxCatCount " + std::to_string(categories));
  if (c.type == CascadeFeatureType::kLbp && categories != 256)
    return unsupported(std::string(name_) + ": an LBP cascade with maxCatCount " + std::to_string(categories) +
                       " (256 expected)");
  const int subset_words = (categories + 31) / 32;
  const int node_step = 3 + (categories > 0 ? subset_words : 1);

  // Features first: the trees refer to them by index.
  int features = 0;
  SR_RETURN_IF_ERROR(need(top, "features", &features));
  SR_RETURN_IF_ERROR(read_features(features, &c));
  const int feature_count = static_cast<int>(c.type == CascadeFeatureType::kHaar ? c.haar.size() : c.lbp.size());

  int stages = 0;
  SR_RETURN_IF_ERROR(need(top, "stages", &stages));
  std::vector<double> values;
  int si = 0;
  for (int s = doc_.node(stages).first_child; s >= 0; s = doc_.node(s).next_sibling, ++si) {
    const std::string where = "stage " + std::to_string(si);
    CascadeStage stage;
    int th = 0, weak = 0;
    SR_RETURN_IF_ERROR(need(s, "stageThreshold", &th));
    double threshold = 0;
    SR_RETURN_IF_ERROR(read_double(th, &threshold));
    // OpenCV: (float)stageThreshold - THRESHOLD_EPS, in float.
    stage.threshold = static_cast<float>(threshold) - 1e-5f;
    SR_RETURN_IF_ERROR(need(s, "weakClassifiers", &weak));
    stage.first_tree = static_cast<int>(c.trees.size());
    int ti = 0;
    for (int w = doc_.node(weak).first_child; w >= 0; w = doc_.node(w).next_sibling, ++ti) {
      const std::string at = where + " tree " + std::to_string(ti);
      int in = 0, lv = 0;
      SR_RETURN_IF_ERROR(need(w, "internalNodes", &in));
      SR_RETURN_IF_ERROR(need(w, "leafValues", &lv));
      SR_RETURN_IF_ERROR(read_numbers(in, &values));
      if (values.empty() || values.size() % node_step != 0)
        return err(in, at + ": internalNodes has " + std::to_string(values.size()) + " values, not a multiple of " +
                           std::to_string(node_step));
      CascadeTree tree;
      tree.first_node = static_cast<int>(c.nodes.size());
      tree.node_count = static_cast<int>(values.size() / node_step);
      tree.first_leaf = static_cast<int>(c.leaves.size());
      for (int k = 0; k < tree.node_count; ++k) {
        const double* v = &values[static_cast<size_t>(k) * node_step];
        CascadeNode nd;
        // A child > 0 is a later node of the tree (so every walk ends at a
        // leaf); <= 0 is a leaf of the tree.
        if (!is_int(v[0], -tree.node_count, tree.node_count - 1) || !is_int(v[1], -tree.node_count, tree.node_count - 1))
          return err(in, at + " node " + std::to_string(k) + ": child index out of the tree");
        nd.left = static_cast<int>(v[0]);
        nd.right = static_cast<int>(v[1]);
        if ((nd.left > 0 && nd.left <= k) || (nd.right > 0 && nd.right <= k))
          return err(in, at + " node " + std::to_string(k) + ": a child node that is not a later node (a cycle)");
        if (!is_int(v[2], 0, feature_count - 1))
          return err(in, at + " node " + std::to_string(k) + ": feature index " + std::to_string(v[2]) +
                             " is not one of the " + std::to_string(feature_count) + " features");
        nd.feature = static_cast<int>(v[2]);
        if (categories > 0) {
          for (int j = 0; j < subset_words; ++j) {
            if (!is_int(v[3 + j], INT32_MIN, INT32_MAX))
              return err(in, at + " node " + std::to_string(k) + ": a subset word that is no 32-bit integer");
            c.subsets.push_back(static_cast<uint32_t>(static_cast<int32_t>(v[3 + j])));
          }
        } else {
          nd.threshold = static_cast<float>(v[3]);
        }
        c.nodes.push_back(nd);
      }
      SR_RETURN_IF_ERROR(read_numbers(lv, &values));
      if (static_cast<int>(values.size()) != tree.node_count + 1)
        return err(lv, at + ": " + std::to_string(values.size()) + " leafValues for " + std::to_string(tree.node_count) +
                           " nodes (node count + 1 expected)");
      for (double x : values) c.leaves.push_back(static_cast<float>(x));
      c.max_tree_nodes = std::max(c.max_tree_nodes, tree.node_count);
      c.trees.push_back(tree);
    }
    stage.tree_count = ti;
    if (ti == 0) return err(weak, where + " has no weak classifier");
    c.stages.push_back(stage);
  }
  if (c.stages.empty()) return err(stages, "<stages> is empty");
  *out = std::move(c);
  return Status::ok();
}

Status CascadeReader::read_features(int features, Cascade* c) {
  std::vector<double> v;
  int fi = 0;
  for (int f = doc_.node(features).first_child; f >= 0; f = doc_.node(f).next_sibling, ++fi) {
    const std::string at = "feature " + std::to_string(fi);
    if (c->type == CascadeFeatureType::kHaar) {
      CascadeHaarFeature h;
      if (const int tn = doc_.child(f, "tilted"); tn >= 0) {
        int tilted = 0;
        SR_RETURN_IF_ERROR(read_int(tn, 0, 1, &tilted));
        h.tilted = tilted != 0;
      }
      int rects = 0;
      SR_RETURN_IF_ERROR(need(f, "rects", &rects));
      for (int r = doc_.node(rects).first_child; r >= 0; r = doc_.node(r).next_sibling) {
        if (h.rect_count == 3) return err(r, at + " has more than 3 rectangles");
        SR_RETURN_IF_ERROR(read_numbers(r, &v));
        if (v.size() != 5) return err(r, at + ": a rectangle is 'x y w h weight', " + std::to_string(v.size()) + " values");
        for (int k = 0; k < 4; ++k)
          if (!is_int(v[k], 0, 1024)) return err(r, at + ": rectangle coordinates must be integers in [0, 1024]");
        CascadeRect rc{static_cast<int>(v[0]), static_cast<int>(v[1]), static_cast<int>(v[2]), static_cast<int>(v[3])};
        // Every corner the integral images are read at must lie in the
        // window (OpenCV does not check; a file that breaks this would read
        // outside its buffers).
        const bool inside = h.tilted ? (rc.x - rc.h >= 0 && rc.x + rc.w <= c->window_w && rc.y + rc.w + rc.h <= c->window_h)
                                     : (rc.x + rc.w <= c->window_w && rc.y + rc.h <= c->window_h);
        if (!inside) return err(r, at + ": a rectangle reaches outside the " + std::to_string(c->window_w) + "x" +
                                       std::to_string(c->window_h) + " window");
        h.rect[h.rect_count] = rc;
        h.weight[h.rect_count] = static_cast<float>(v[4]);
        ++h.rect_count;
      }
      if (h.rect_count < 2) return err(rects, at + " has fewer than 2 rectangles");
      c->has_tilted = c->has_tilted || h.tilted;
      c->haar.push_back(h);
    } else {
      int rn = 0;
      SR_RETURN_IF_ERROR(need(f, "rect", &rn));
      SR_RETURN_IF_ERROR(read_numbers(rn, &v));
      if (v.size() != 4) return err(rn, at + ": an LBP rect is 'x y w h', " + std::to_string(v.size()) + " values");
      for (int k = 0; k < 4; ++k)
        if (!is_int(v[k], 0, 1024)) return err(rn, at + ": rect values must be integers in [0, 1024]");
      CascadeRect rc{static_cast<int>(v[0]), static_cast<int>(v[1]), static_cast<int>(v[2]), static_cast<int>(v[3])};
      if (rc.w < 1 || rc.h < 1 || rc.x + 3 * rc.w > c->window_w || rc.y + 3 * rc.h > c->window_h)
        return err(rn, at + ": the 3x3 blocks of the rect do not fit the window");
      c->lbp.push_back(rc);
    }
  }
  if (fi == 0) return err(features, "<features> is empty");
  return Status::ok();
}

// OpenCV's cvRound: to nearest, ties to even (the SSE conversion in the
// default rounding mode).
inline int round_int(double v) { return static_cast<int>(std::lrint(v)); }
inline int round_int(float v) { return static_cast<int>(std::lrintf(v)); }

inline int32_t rect_sum(const uint32_t* p, const int32_t* o) {
  // Modular: the true sum of a window rectangle fits 31 bits.
  return static_cast<int32_t>(p[o[0]] - p[o[1]] - p[o[2]] + p[o[3]]);
}

}  // namespace

Status parse_cascade(std::string_view xml, Cascade* out, std::string_view name) {
  XmlDoc doc;
  SR_RETURN_IF_ERROR(doc.parse(xml, name));
  return CascadeReader(doc, name).read(out);
}

Status load_cascade(const std::string& path, Cascade* out) {
  FILE* f = std::fopen(path.c_str(), "rb");
  if (!f) {
    const int e = errno;
    if (e == ENOENT)
      return io_error("cascade '" + path + "' not found (Debian's opencv-data package provides /usr/share/opencv4/)");
    return io_error("cannot open cascade '" + path + "': " + std::strerror(e));
  }
  std::string text;
  char buf[1 << 16];
  size_t got = 0;
  constexpr size_t kMaxBytes = 64u << 20;  // the largest OpenCV cascade is under 3 MB
  while ((got = std::fread(buf, 1, sizeof buf, f)) > 0) {
    text.append(buf, got);
    if (text.size() > kMaxBytes) {
      std::fclose(f);
      return invalid_argument("cascade '" + path + "' is larger than 64 MiB");
    }
  }
  const bool failed = std::ferror(f) != 0;
  std::fclose(f);
  if (failed) return io_error("cannot read cascade '" + path + "'");
  return parse_cascade(text, out, path);
}

// ---------------------------------------------------------------------------
// The detector.

Status CascadeDetector::open(const Cascade& cascade, int max_width, int max_height, const CascadeSettings& s) {
  open_ = false;
  if (cascade.stages.empty() || cascade.window_w <= 0 || cascade.window_h <= 0)
    return invalid_argument("cascade detector: the cascade is empty");
  if (max_width < 1 || max_height < 1 || max_width > 8192 || max_height > 8192)
    return invalid_argument("cascade detector: frame size " + std::to_string(max_width) + "x" +
                            std::to_string(max_height) + " outside 1..8192");
  if (!(s.scale_factor > 1.0) || !(s.scale_factor <= 4.0))
    return invalid_argument("cascade detector: scale factor " + std::to_string(s.scale_factor) + " outside (1, 4]");
  if (s.max_raw_hits < 1 || s.max_raw_hits > (1 << 20))
    return invalid_argument("cascade detector: max_raw_hits " + std::to_string(s.max_raw_hits) + " outside 1..1048576");
  if (s.min_width < 0 || s.min_height < 0 || s.max_width < 0 || s.max_height < 0)
    return invalid_argument("cascade detector: negative object size limit");
  cascade_ = cascade;
  settings_ = s;
  max_w_ = max_width;
  max_h_ = max_height;
  istride_ = max_w_ + 1;

  // Offsets of every feature's corners from a window's origin in the integral
  // images: the stride is fixed, so they serve every pyramid level.
  const int st = istride_;
  auto sum_ofs = [st](const CascadeRect& r, int32_t* o) {
    o[0] = r.x + st * r.y;
    o[1] = r.x + r.w + st * r.y;
    o[2] = r.x + st * (r.y + r.h);
    o[3] = r.x + r.w + st * (r.y + r.h);
  };
  haar_ofs_.clear();
  lbp_ofs_.clear();
  if (cascade_.type == CascadeFeatureType::kHaar) {
    haar_ofs_.resize(cascade_.haar.size());
    for (size_t i = 0; i < cascade_.haar.size(); ++i) {
      const CascadeHaarFeature& f = cascade_.haar[i];
      HaarOffsets& h = haar_ofs_[i];
      std::memset(&h, 0, sizeof h);
      h.rect_count = f.rect_count;
      h.tilted = f.tilted;
      for (int k = 0; k < 3; ++k) h.weight[k] = f.weight[k];
      for (int k = 0; k < f.rect_count; ++k) {
        const CascadeRect& r = f.rect[k];
        if (f.tilted) {
          // CV_TILTED_OFS: top (x, y), left (x - h, y + h), right (x + w, y + w), bottom.
          h.ofs[k][0] = r.x + st * r.y;
          h.ofs[k][1] = r.x - r.h + st * (r.y + r.h);
          h.ofs[k][2] = r.x + r.w + st * (r.y + r.w);
          h.ofs[k][3] = r.x + r.w - r.h + st * (r.y + r.w + r.h);
        } else {
          sum_ofs(r, h.ofs[k]);
        }
      }
    }
    // OpenCV normalises by the standard deviation of the window one pixel in.
    const CascadeRect norm{1, 1, cascade_.window_w - 2, cascade_.window_h - 2};
    sum_ofs(norm, norm_ofs_);
    norm_area_ = static_cast<double>(norm.w) * norm.h;
  } else {
    lbp_ofs_.resize(cascade_.lbp.size());
    for (size_t i = 0; i < cascade_.lbp.size(); ++i) {
      const CascadeRect& r = cascade_.lbp[i];
      // The 4x4 corner grid of the 3x3 blocks, row-major.
      for (int gy = 0; gy < 4; ++gy)
        for (int gx = 0; gx < 4; ++gx) lbp_ofs_[i].ofs[gy * 4 + gx] = r.x + gx * r.w + st * (r.y + gy * r.h);
    }
  }

  // Scales: at most as many as fit the largest frame.
  int levels = 0;
  for (double factor = 1;; factor *= s.scale_factor) {
    if (round_int(cascade_.window_w * factor) > max_w_ || round_int(cascade_.window_h * factor) > max_h_) break;
    ++levels;
  }
  all_scales_.assign(static_cast<size_t>(levels) + 1, 0.f);
  scales_.assign(static_cast<size_t>(levels) + 1, 0.f);
  scale_count_ = 0;

  const size_t ipx = static_cast<size_t>(max_w_ + 1) * (max_h_ + 1);
  level_.assign(static_cast<size_t>(max_w_) * max_h_, 0);
  sum_.assign(ipx, 0);
  if (cascade_.type == CascadeFeatureType::kHaar)
    sqsum_.assign(ipx, 0);
  else
    sqsum_.clear();
  if (cascade_.has_tilted)
    tilted_.assign(ipx, 0);
  else
    tilted_.clear();
  xofs_.assign(max_w_, 0);
  xalpha_.assign(static_cast<size_t>(2) * max_w_, 0);
  hrow_[0].assign(max_w_, 0);
  hrow_[1].assign(max_w_, 0);
  level_w_ = level_h_ = 0;

  const size_t cap = static_cast<size_t>(s.max_raw_hits);
  hits_.assign(cap, CascadeDetection{});
  detections_.assign(cap, CascadeDetection{});
  parent_.assign(cap, 0);
  label_.assign(cap, 0);
  class_count_.assign(cap, 0);
  class_sum_.assign(4 * cap, 0);
  class_rect_.assign(cap, CascadeDetection{});
  hit_count_ = detection_count_ = 0;
  overflow_ = windows_ = 0;
  open_ = true;
  return Status::ok();
}

Status CascadeDetector::check_frame(const uint8_t* gray, int width, int height, int stride) const {
  if (!open_) return invalid_argument("cascade detector: not open");
  if (!gray || width < 1 || height < 1 || stride < width)
    return invalid_argument("cascade detector: bad frame (" + std::to_string(width) + "x" + std::to_string(height) +
                            ", stride " + std::to_string(stride) + ")");
  if (width > max_w_ || height > max_h_)
    return invalid_argument("cascade detector: frame " + std::to_string(width) + "x" + std::to_string(height) +
                            " larger than the " + std::to_string(max_w_) + "x" + std::to_string(max_h_) +
                            " it was opened for");
  return Status::ok();
}

int CascadeDetector::plan_levels(int width, int height) {
  scale_count_ = 0;
  const int ww = cascade_.window_w, wh = cascade_.window_h;
  // CascadeClassifierImpl::detectMultiScaleNoGrouping: every factor whose
  // window fits the frame, then those within the size limits.
  if (width < ww || height < wh) return 0;
  const int max_w = settings_.max_width > 0 ? settings_.max_width : width;
  const int max_h = settings_.max_height > 0 ? settings_.max_height : height;
  int all = 0;
  for (double factor = 1;; factor *= settings_.scale_factor) {
    if (round_int(ww * factor) > width || round_int(wh * factor) > height) break;
    if (all == static_cast<int>(all_scales_.size())) break;  // cannot happen for a frame within the open size
    all_scales_[all++] = static_cast<float>(factor);
  }
  for (int i = 0; i < all; ++i) {
    // int * float, in float, as OpenCV's second pass computes it.
    const int sw = round_int(static_cast<float>(ww) * all_scales_[i]);
    const int sh = round_int(static_cast<float>(wh) * all_scales_[i]);
    if (sw > max_w || sh > max_h) break;
    if (sw < settings_.min_width || sh < settings_.min_height) continue;
    scales_[scale_count_++] = all_scales_[i];
  }
  // min == max between two scales: OpenCV takes the nearest one.
  if (scale_count_ == 0 && all > 0) {
    int best = 0;
    double best_d = 0;
    for (int i = 0; i < all; ++i) {
      const int sw = round_int(static_cast<float>(ww) * all_scales_[i]);
      const int sh = round_int(static_cast<float>(wh) * all_scales_[i]);
      const double d = static_cast<double>(settings_.min_width - sw) * (settings_.min_width - sw) +
                       static_cast<double>(settings_.min_height - sh) * (settings_.min_height - sh);
      if (i == 0 || best_d > d) best = i, best_d = d;
    }
    scales_[scale_count_++] = all_scales_[best];
  }
  return scale_count_;
}

// The pyramid level: cv::resize(src, dst, dsize, 0, 0, INTER_LINEAR_EXACT),
// which is what OpenCV 4's cascade search resizes with (INTER_LINEAR gives
// other pixels, hence other hits; checked against Debian's OpenCV 4.6, whose
// levels and raw hits these are, bit for bit). Source positions in double, 8.8
// fixed-point weights rounded to nearest even, a horizontal pass into 8.8
// values, a vertical pass rounded from 16.16; positions left of the first
// source sample take it, those right of the last take the last. An exact
// halving is INTER_AREA's 2x2 mean there too.
void CascadeDetector::resize_level(const uint8_t* src, int sw, int sh, int stride, int dw, int dh) {
  uint8_t* dst = level_.data();
  const int ds = max_w_;
  if (dw == sw && dh == sh) {
    for (int y = 0; y < sh; ++y) std::memcpy(dst + static_cast<size_t>(y) * ds, src + static_cast<size_t>(y) * stride, sw);
    return;
  }
  const double inv_sx = static_cast<double>(dw) / sw, inv_sy = static_cast<double>(dh) / sh;
  const double scale_x = 1. / inv_sx, scale_y = 1. / inv_sy;
  const int iscale_x = round_int(scale_x), iscale_y = round_int(scale_y);
  const bool area_fast = std::abs(scale_x - iscale_x) < DBL_EPSILON && std::abs(scale_y - iscale_y) < DBL_EPSILON;
  if (area_fast && iscale_x == 2 && iscale_y == 2) {
    for (int y = 0; y < dh; ++y) {
      const uint8_t* s0 = src + static_cast<size_t>(2 * y) * stride;
      const uint8_t* s1 = s0 + stride;
      uint8_t* d = dst + static_cast<size_t>(y) * ds;
      for (int x = 0; x < dw; ++x) d[x] = static_cast<uint8_t>((s0[2 * x] + s0[2 * x + 1] + s1[2 * x] + s1[2 * x + 1] + 2) >> 2);
    }
    return;
  }
  // Per output column: the source column and its 8.8 weight pair; a weight
  // pair (256, 0) at the first or last column for positions beyond them.
  for (int dx = 0; dx < dw; ++dx) {
    const double f = scale_x * (dx + 0.5) - 0.5;
    const int i = static_cast<int>(std::floor(f));
    if (i >= 0 && sw > 1 && i < sw - 1) {
      const int c1 = round_int((f - i) * 256.0);
      xofs_[dx] = i;
      xalpha_[2 * dx] = static_cast<int16_t>(256 - c1);
      xalpha_[2 * dx + 1] = static_cast<int16_t>(c1);
    } else {
      xofs_[dx] = (i >= 0 && sw > 1) ? sw - 1 : 0;
      xalpha_[2 * dx] = 256;
      xalpha_[2 * dx + 1] = 0;
    }
  }
  auto hresize = [&](int row, int32_t* out) {
    const uint8_t* s = src + static_cast<size_t>(row) * stride;
    for (int dx = 0; dx < dw; ++dx) {
      const int sx = xofs_[dx];
      int32_t v = s[sx] * xalpha_[2 * dx];
      if (xalpha_[2 * dx + 1] != 0) v += s[sx + 1] * xalpha_[2 * dx + 1];
      out[dx] = v;
    }
  };
  int have[2] = {-1, -1};
  for (int dy = 0; dy < dh; ++dy) {
    const double f = scale_y * (dy + 0.5) - 0.5;
    const int i = static_cast<int>(std::floor(f));
    uint8_t* d = dst + static_cast<size_t>(dy) * ds;
    int r0 = 0, r1 = 0, b1 = 0;
    bool single = true;
    if (i >= 0 && sh > 1) {
      if (i < sh - 1) {
        r0 = i, r1 = i + 1, b1 = round_int((f - i) * 256.0), single = false;
      } else {
        r0 = r1 = sh - 1;
      }
    }
    // Reuse horizontally resized rows from the previous output row.
    int s0 = have[0] == r0 ? 0 : have[1] == r0 ? 1 : -1;
    int s1 = have[0] == r1 ? 0 : have[1] == r1 ? 1 : -1;
    if (s0 < 0) {
      s0 = s1 == 0 ? 1 : 0;
      hresize(r0, hrow_[s0].data());
      have[s0] = r0;
    }
    if (r1 == r0) {
      s1 = s0;
    } else if (s1 < 0) {
      s1 = 1 - s0;
      hresize(r1, hrow_[s1].data());
      have[s1] = r1;
    }
    const int32_t* S0 = hrow_[s0].data();
    const int32_t* S1 = hrow_[s1].data();
    if (single) {
      for (int x = 0; x < dw; ++x) d[x] = static_cast<uint8_t>(std::min((S0[x] + 128) >> 8, 255));
    } else {
      const int b0 = 256 - b1;
      for (int x = 0; x < dw; ++x) d[x] = static_cast<uint8_t>(std::min((S0[x] * b0 + S1[x] * b1 + 32768) >> 16, 255));
    }
  }
}

void CascadeDetector::build_integrals() {
  const int w = level_w_, h = level_h_, st = istride_;
  const uint8_t* px = level_.data();
  const bool haar = cascade_.type == CascadeFeatureType::kHaar;
  uint32_t* sum = sum_.data();
  uint64_t* sq = haar ? sqsum_.data() : nullptr;
  for (int x = 0; x <= w; ++x) {
    sum[x] = 0;
    if (sq) sq[x] = 0;
  }
  for (int y = 0; y < h; ++y) {
    const uint8_t* row = px + static_cast<size_t>(y) * max_w_;
    uint32_t* s = sum + static_cast<size_t>(y + 1) * st;
    const uint32_t* sp = s - st;
    uint32_t acc = 0;
    s[0] = 0;
    for (int x = 0; x < w; ++x) {
      acc += row[x];
      s[x + 1] = sp[x + 1] + acc;
    }
    if (sq) {
      uint64_t* q = sq + static_cast<size_t>(y + 1) * st;
      const uint64_t* qp = q - st;
      uint64_t qa = 0;
      q[0] = 0;
      for (int x = 0; x < w; ++x) {
        qa += static_cast<uint32_t>(row[x]) * row[x];
        q[x + 1] = qp[x + 1] + qa;
      }
    }
  }
  if (!cascade_.has_tilted) return;
  // tilted(X, Y) = sum of pixels (x, y) with y < Y and |x - X + 1| <= Y - y - 1
  // (OpenCV's integral(), the upward cone from (X - 1, Y - 1)), by
  //   T(X, Y) = T(X-1, Y-1) + T(X+1, Y-1) - T(X, Y-2) + I(X-1, Y-1) + I(X-1, Y-2),
  // with T(0, Y) = T(1, Y-1) and T(W+1, Y) = T(W, Y-1) at the sides (the
  // cones differ there only by pixels outside the image). Modular uint32: the
  // rectangle differences are exact.
  uint32_t* t = tilted_.data();
  for (int x = 0; x <= w; ++x) t[x] = 0;
  for (int y = 1; y <= h; ++y) {
    uint32_t* r = t + static_cast<size_t>(y) * st;
    const uint32_t* r1 = r - st;                            // row y - 1
    const uint32_t* r2 = y >= 2 ? r - 2 * static_cast<size_t>(st) : nullptr;  // row y - 2
    const uint8_t* i1 = px + static_cast<size_t>(y - 1) * max_w_;
    const uint8_t* i2 = y >= 2 ? i1 - max_w_ : nullptr;
    r[0] = w >= 1 ? r1[1] : 0;
    for (int x = 1; x <= w; ++x) {
      const uint32_t right = x + 1 <= w ? r1[x + 1] : (r2 ? r2[w] : 0);
      uint32_t v = r1[x - 1] + right + i1[x - 1];
      if (r2) v = v - r2[x] + i2[x - 1];
      r[x] = v;
    }
  }
}

Status CascadeDetector::build_level(const uint8_t* gray, int width, int height, int stride, int k) {
  SR_RETURN_IF_ERROR(check_frame(gray, width, height, stride));
  if (k < 0 || k >= scale_count_) return invalid_argument("cascade detector: level " + std::to_string(k) + " not planned");
  const float sc = scales_[k];
  // Level size: the frame over the scale, in float (int / float), rounded.
  level_w_ = round_int(static_cast<float>(width) / sc);
  level_h_ = round_int(static_cast<float>(height) / sc);
  level_w_ = std::clamp(level_w_, 1, max_w_);
  level_h_ = std::clamp(level_h_, 1, max_h_);
  resize_level(gray, width, height, stride, level_w_, level_h_);
  build_integrals();
  return Status::ok();
}

int CascadeDetector::classify(int x, int y, double* stage_sum) const {
  const Cascade& c = cascade_;
  const size_t origin = static_cast<size_t>(y) * istride_ + x;
  const uint32_t* p = sum_.data() + origin;
  *stage_sum = 0;
  if (c.type == CascadeFeatureType::kHaar) {
    const uint32_t* pt = c.has_tilted ? tilted_.data() + origin : nullptr;
    const uint64_t* q = sqsum_.data() + origin;
    const int32_t* n = norm_ofs_;
    const int32_t valsum = rect_sum(p, n);
    const uint64_t valsq = q[n[0]] - q[n[1]] - q[n[2]] + q[n[3]];
    // HaarEvaluator::setWindow: 1 / (area * standard deviation), and windows
    // whose deviation is <= 10 grey levels are rejected before stage 0.
    double nf = norm_area_ * static_cast<double>(valsq) - static_cast<double>(valsum) * valsum;
    if (!(nf > 0.)) return -1;
    nf = std::sqrt(nf);
    const float vnf = static_cast<float>(1. / nf);
    if (!(norm_area_ * vnf < 1e-1)) return -1;
    const HaarOffsets* fo = haar_ofs_.data();
    auto value = [&](int fi) -> float {
      const HaarOffsets& f = fo[fi];
      const uint32_t* b = f.tilted ? pt : p;
      float ret = f.weight[0] * static_cast<float>(rect_sum(b, f.ofs[0])) +
                  f.weight[1] * static_cast<float>(rect_sum(b, f.ofs[1]));
      if (f.weight[2] != 0.0f) ret += f.weight[2] * static_cast<float>(rect_sum(b, f.ofs[2]));
      return ret * vnf;
    };
    for (size_t si = 0; si < c.stages.size(); ++si) {
      const CascadeStage& st = c.stages[si];
      double sum = 0;
      const CascadeTree* tr = c.trees.data() + st.first_tree;
      for (int ti = 0; ti < st.tree_count; ++ti) {
        const CascadeNode* nodes = c.nodes.data() + tr[ti].first_node;
        int idx = 0;
        do {
          const CascadeNode& nd = nodes[idx];
          idx = value(nd.feature) < nd.threshold ? nd.left : nd.right;
        } while (idx > 0);
        sum += c.leaves[tr[ti].first_leaf - idx];
      }
      *stage_sum = sum;
      if (sum < st.threshold) return -static_cast<int>(si);
    }
    return 1;
  }
  const LbpOffsets* fo = lbp_ofs_.data();
  auto code = [&](int fi) -> int {
    const int32_t* o = fo[fi].ofs;
    auto block = [&](int a, int b, int cc, int d) {
      return static_cast<int32_t>(p[o[a]] - p[o[b]] - p[o[cc]] + p[o[d]]);
    };
    const int32_t cval = block(5, 6, 9, 10);
    // Clockwise from the top-left block, as LBPEvaluator::OptFeature::calc.
    return (block(0, 1, 4, 5) >= cval ? 128 : 0) | (block(1, 2, 5, 6) >= cval ? 64 : 0) |
           (block(2, 3, 6, 7) >= cval ? 32 : 0) | (block(6, 7, 10, 11) >= cval ? 16 : 0) |
           (block(10, 11, 14, 15) >= cval ? 8 : 0) | (block(9, 10, 13, 14) >= cval ? 4 : 0) |
           (block(8, 9, 12, 13) >= cval ? 2 : 0) | (block(4, 5, 8, 9) >= cval ? 1 : 0);
  };
  for (size_t si = 0; si < c.stages.size(); ++si) {
    const CascadeStage& st = c.stages[si];
    double sum = 0;
    const CascadeTree* tr = c.trees.data() + st.first_tree;
    for (int ti = 0; ti < st.tree_count; ++ti) {
      const int first = tr[ti].first_node;
      int idx = 0;
      do {
        const CascadeNode& nd = c.nodes[first + idx];
        const int cv = code(nd.feature);
        const uint32_t* subset = c.subsets.data() + static_cast<size_t>(first + idx) * 8;
        idx = (subset[cv >> 5] & (1u << (cv & 31))) ? nd.left : nd.right;
      } while (idx > 0);
      sum += c.leaves[tr[ti].first_leaf - idx];
    }
    *stage_sum = sum;
    if (sum < st.threshold) return -static_cast<int>(si);
  }
  return 1;
}

int CascadeDetector::classify_reference(int x, int y, double* stage_sum) const {
  const Cascade& c = cascade_;
  const uint8_t* img = level_.data();
  const int stride = max_w_;
  // Sum of the upright rectangle r of the window at (x, y), pixel by pixel.
  auto box = [&](const CascadeRect& r) {
    int64_t s = 0;
    for (int yy = y + r.y; yy < y + r.y + r.h; ++yy)
      for (int xx = x + r.x; xx < x + r.x + r.w; ++xx) s += img[static_cast<size_t>(yy) * stride + xx];
    return s;
  };
  // A tilted rectangle (top corner (x0, y0), w down-right, h down-left) is the
  // set of pixels with x0 + y0 - 2 < u <= x0 + y0 + 2w - 2 and y0 - x0 < v <=
  // y0 - x0 + 2h, where u = px + py, v = py - px (window coordinates): what
  // the four tilted-integral corners add up to.
  auto tilted_box = [&](const CascadeRect& r) {
    int64_t s = 0;
    for (int py = r.y - 1; py <= r.y + r.w + r.h + 1; ++py)
      for (int pxx = r.x - r.h - 1; pxx <= r.x + r.w + 1; ++pxx) {
        const int u = pxx + py, v = py - pxx;
        if (u > r.x + r.y - 2 && u <= r.x + r.y + 2 * r.w - 2 && v > r.y - r.x && v <= r.y - r.x + 2 * r.h) {
          const int ix = x + pxx, iy = y + py;
          if (ix >= 0 && iy >= 0 && ix < level_w_ && iy < level_h_) s += img[static_cast<size_t>(iy) * stride + ix];
        }
      }
    return s;
  };
  *stage_sum = 0;
  float vnf = 1.f;
  if (c.type == CascadeFeatureType::kHaar) {
    int64_t s = 0, s2 = 0;
    for (int yy = y + 1; yy < y + c.window_h - 1; ++yy)
      for (int xx = x + 1; xx < x + c.window_w - 1; ++xx) {
        const int v = img[static_cast<size_t>(yy) * stride + xx];
        s += v;
        s2 += v * v;
      }
    const double area = static_cast<double>(c.window_w - 2) * (c.window_h - 2);
    double nf = area * static_cast<double>(s2) - static_cast<double>(s) * static_cast<double>(s);
    if (!(nf > 0.)) return -1;
    nf = std::sqrt(nf);
    vnf = static_cast<float>(1. / nf);
    if (!(area * vnf < 1e-1)) return -1;
  }
  auto haar_value = [&](int fi) {
    const CascadeHaarFeature& f = c.haar[fi];
    float sums[3] = {0, 0, 0};
    for (int k = 0; k < f.rect_count; ++k)
      sums[k] = static_cast<float>(f.tilted ? tilted_box(f.rect[k]) : box(f.rect[k]));
    float ret = f.weight[0] * sums[0] + f.weight[1] * sums[1];
    if (f.weight[2] != 0.0f) ret += f.weight[2] * sums[2];
    return ret * vnf;
  };
  auto lbp_code = [&](int fi) {
    const CascadeRect& r = c.lbp[fi];
    int64_t b[3][3];
    for (int by = 0; by < 3; ++by)
      for (int bx = 0; bx < 3; ++bx) b[by][bx] = box(CascadeRect{r.x + bx * r.w, r.y + by * r.h, r.w, r.h});
    const int64_t cv = b[1][1];
    // Bit 7 is the top-left block, then clockwise around the centre.
    const int64_t ring[8] = {b[0][0], b[0][1], b[0][2], b[1][2], b[2][2], b[2][1], b[2][0], b[1][0]};
    int code = 0;
    for (int k = 0; k < 8; ++k)
      if (ring[k] >= cv) code |= 128 >> k;
    return code;
  };
  for (size_t si = 0; si < c.stages.size(); ++si) {
    const CascadeStage& st = c.stages[si];
    double sum = 0;
    for (int ti = st.first_tree; ti < st.first_tree + st.tree_count; ++ti) {
      const CascadeTree& tree = c.trees[ti];
      int idx = 0;
      for (;;) {
        const int ni = tree.first_node + idx;
        const CascadeNode& nd = c.nodes[ni];
        bool left = false;
        if (c.type == CascadeFeatureType::kHaar) {
          left = haar_value(nd.feature) < nd.threshold;
        } else {
          const int code = lbp_code(nd.feature);
          left = (c.subsets[static_cast<size_t>(ni) * 8 + code / 32] >> (code % 32)) & 1u;
        }
        idx = left ? nd.left : nd.right;
        if (idx <= 0) break;
      }
      sum += c.leaves[tree.first_leaf - idx];
    }
    *stage_sum = sum;
    if (sum < st.threshold) return -static_cast<int>(si);
  }
  return 1;
}

Status CascadeDetector::search(const uint8_t* gray, int width, int height, int stride, bool reference) {
  SR_RETURN_IF_ERROR(check_frame(gray, width, height, stride));
  hit_count_ = detection_count_ = 0;
  overflow_ = windows_ = 0;
  const int levels = plan_levels(width, height);
  const int ww = cascade_.window_w, wh = cascade_.window_h;
  const int cap = static_cast<int>(hits_.size());
  for (int k = 0; k < levels; ++k) {
    SR_RETURN_IF_ERROR(build_level(gray, width, height, stride, k));
    const float sc = scales_[k];
    // OpenCV steps 2 pixels below scale 2 and 1 above, and skips the next
    // window after a stage-0 rejection.
    const int step = sc >= 2 ? 1 : 2;
    const int win_w = round_int(static_cast<float>(ww) * sc), win_h = round_int(static_cast<float>(wh) * sc);
    const int xs = std::max(level_w_ + 1 - ww, 0), ys = std::max(level_h_ + 1 - wh, 0);
    for (int y = 0; y < ys; y += step) {
      for (int x = 0; x < xs; x += step) {
        double stage_sum = 0;
        const int code = reference ? classify_reference(x, y, &stage_sum) : classify(x, y, &stage_sum);
        ++windows_;
        if (code > 0) {
          if (hit_count_ < cap) {
            CascadeDetection& h = hits_[hit_count_++];
            h.x = round_int(static_cast<float>(x) * sc);
            h.y = round_int(static_cast<float>(y) * sc);
            h.w = win_w;
            h.h = win_h;
            h.neighbors = 1;
          } else {
            ++overflow_;
          }
        }
        if (code == 0) x += step;
      }
    }
  }
  group(width, height);
  return Status::ok();
}

Status CascadeDetector::detect(const uint8_t* gray, int width, int height, int stride) {
  return search(gray, width, height, stride, false);
}

Status CascadeDetector::detect_reference(const uint8_t* gray, int width, int height, int stride) {
  return search(gray, width, height, stride, true);
}

// cv::groupRectangles(rects, weights, minNeighbors, 0.2): classes of similar
// rectangles (the connected components of SimilarRects, numbered in the order
// of their first member), averaged; classes with no more than minNeighbors
// members dropped, and so are those inside a larger, stronger class; then
// clipped to the frame (CascadeClassifier::detectMultiScale's clipObjects).
void CascadeDetector::group(int frame_w, int frame_h) {
  const int n = hit_count_;
  const int threshold = settings_.min_neighbors;
  const double eps = 0.2;
  int out = 0;
  auto emit = [&](const CascadeDetection& r) {
    const int x0 = std::max(r.x, 0), y0 = std::max(r.y, 0);
    const int x1 = std::min(r.x + r.w, frame_w), y1 = std::min(r.y + r.h, frame_h);
    if (x1 <= x0 || y1 <= y0) return;
    detections_[out++] = CascadeDetection{x0, y0, x1 - x0, y1 - y0, r.neighbors};
  };
  if (threshold <= 0 || n == 0) {
    for (int i = 0; i < n; ++i) emit(hits_[i]);
    detection_count_ = out;
    return;
  }
  int32_t* parent = parent_.data();
  auto find = [parent](int a) {
    while (parent[a] != a) {
      parent[a] = parent[parent[a]];
      a = parent[a];
    }
    return a;
  };
  for (int i = 0; i < n; ++i) parent[i] = i;
  const CascadeDetection* r = hits_.data();
  for (int i = 0; i < n; ++i)
    for (int j = i + 1; j < n; ++j) {
      const double delta = eps * (std::min(r[i].w, r[j].w) + std::min(r[i].h, r[j].h)) * 0.5;
      if (std::abs(r[i].x - r[j].x) <= delta && std::abs(r[i].y - r[j].y) <= delta &&
          std::abs(r[i].x + r[i].w - r[j].x - r[j].w) <= delta && std::abs(r[i].y + r[i].h - r[j].y - r[j].h) <= delta) {
        const int a = find(i), b = find(j);
        if (a != b) parent[std::max(a, b)] = std::min(a, b);
      }
    }
  int classes = 0;
  int32_t* label = label_.data();
  for (int i = 0; i < n; ++i) label[i] = -1;
  int32_t* count = class_count_.data();
  int64_t* acc = class_sum_.data();
  for (int i = 0; i < n; ++i) {
    const int root = find(i);
    if (label[root] < 0) {
      label[root] = classes;
      count[classes] = 0;
      acc[4 * classes] = acc[4 * classes + 1] = acc[4 * classes + 2] = acc[4 * classes + 3] = 0;
      ++classes;
    }
    const int cls = label[root];
    acc[4 * cls] += r[i].x;
    acc[4 * cls + 1] += r[i].y;
    acc[4 * cls + 2] += r[i].w;
    acc[4 * cls + 3] += r[i].h;
    ++count[cls];
  }
  CascadeDetection* avg = class_rect_.data();
  for (int k = 0; k < classes; ++k) {
    // OpenCV: the int sums times (1.f / count), in float, rounded.
    const float s = 1.f / static_cast<float>(count[k]);
    avg[k].x = round_int(static_cast<float>(static_cast<int>(acc[4 * k])) * s);
    avg[k].y = round_int(static_cast<float>(static_cast<int>(acc[4 * k + 1])) * s);
    avg[k].w = round_int(static_cast<float>(static_cast<int>(acc[4 * k + 2])) * s);
    avg[k].h = round_int(static_cast<float>(static_cast<int>(acc[4 * k + 3])) * s);
    avg[k].neighbors = count[k];
  }
  for (int i = 0; i < classes; ++i) {
    const CascadeDetection& r1 = avg[i];
    const int n1 = r1.neighbors;
    if (n1 <= threshold) continue;
    bool inside = false;
    for (int j = 0; j < classes && !inside; ++j) {
      const int n2 = avg[j].neighbors;
      if (j == i || n2 <= threshold) continue;
      const CascadeDetection& r2 = avg[j];
      const int dx = round_int(r2.w * eps), dy = round_int(r2.h * eps);
      inside = r1.x >= r2.x - dx && r1.y >= r2.y - dy && r1.x + r1.w <= r2.x + r2.w + dx &&
               r1.y + r1.h <= r2.y + r2.h + dy && (n2 > std::max(3, n1) || n1 < 3);
    }
    if (!inside) emit(r1);
  }
  detection_count_ = out;
}

}  // namespace sr::analysis
