#include "io/scene_file.hpp"

#include "io/mesh.hpp"
#include "io/shapes.hpp"

#include <nlohmann/json.hpp>

#include <algorithm>
#include <cctype>
#include <cfloat>
#include <cmath>
#include <cstdio>
#include <filesystem>
#include <fstream>
#include <initializer_list>
#include <set>
#include <utility>

namespace soak::io {

namespace fs = std::filesystem;
using json = nlohmann::json;

LoadedScene::LoadedScene(LoadedScene&& o) noexcept
    : scene(std::exchange(o.scene, nullptr)), name(std::move(o.name)), path(std::move(o.path)), run(o.run),
      text(std::move(o.text)), shapes(std::move(o.shapes)) {}

LoadedScene& LoadedScene::operator=(LoadedScene&& o) noexcept {
  if (this != &o) {
    soak_scene_destroy(scene);
    scene = std::exchange(o.scene, nullptr);
    name = std::move(o.name);
    path = std::move(o.path);
    run = o.run;
    text = std::move(o.text);
    shapes = std::move(o.shapes);
  }
  return *this;
}

LoadedScene::~LoadedScene() { soak_scene_destroy(scene); }

namespace {

std::string sub(const std::string& path, const std::string& key) { return path.empty() ? key : path + "." + key; }
std::string item(const std::string& path, size_t i) { return path + "[" + std::to_string(i) + "]"; }

std::string num_text(double x) {
  char b[32];
  std::snprintf(b, sizeof b, "%g", x);
  return b;
}
std::string vec_text(const float* v) {
  return "[" + num_text(v[0]) + ", " + num_text(v[1]) + ", " + num_text(v[2]) + "]";
}

// What a JSON value is, for "expected X, found Y".
std::string found(const json& j) {
  switch (j.type()) {
    case json::value_t::null: return "null";
    case json::value_t::boolean: return j.get<bool>() ? "true" : "false";
    case json::value_t::string: return "the string \"" + j.get<std::string>() + "\"";
    case json::value_t::array: return "an array of " + std::to_string(j.size());
    case json::value_t::object: return "an object";
    default: return j.is_number() ? "the number " + j.dump() : "a " + std::string(j.type_name());
  }
}

// Bytes of unchecked text (a command line, what the JSON lexer last read) in
// a message: control and non-ASCII bytes as \xNN, so the message stays valid
// UTF-8 (soak run --json prints it).
std::string printable(const std::string& t) {
  std::string out;
  for (unsigned char c : t) {
    if (c >= 0x20 && c < 0x7f) {
      out += char(c);
    } else {
      char b[8];
      std::snprintf(b, sizeof b, "\\x%02x", c);
      out += b;
    }
  }
  return out;
}
// A caller's text in a message: at most 80 characters of it.
std::string clip(const std::string& t) { return printable(t.size() <= 80 ? t : t.substr(0, 77) + "..."); }

constexpr size_t kMaxDepth = 64;             // arrays and objects nested in a scene or an override value
constexpr size_t kMaxSceneBytes = 16 << 20;  // a scene file (meshes are files of their own)
constexpr size_t kMaxPathChars = 256, kMaxPathSegments = 32;  // an override's key path

// JSON text into a DOM as nlohmann's own parser builds it, refusing duplicate
// keys and nesting deeper than kMaxDepth, and keeping the key path and the
// position of an error (nlohmann's message for 1e400 has no position).
class Reader {
 public:
  explicit Reader(json& root) : dom_(root, false) {}
  bool null() { return value() && dom_.null(); }
  bool boolean(bool v) { return value() && dom_.boolean(v); }
  bool number_integer(json::number_integer_t v) { return value() && dom_.number_integer(v); }
  bool number_unsigned(json::number_unsigned_t v) { return value() && dom_.number_unsigned(v); }
  bool number_float(json::number_float_t v, const std::string& t) { return value() && dom_.number_float(v, t); }
  bool string(std::string& v) { return value() && dom_.string(v); }
  bool binary(json::binary_t& v) { return value() && dom_.binary(v); }
  bool start_object(size_t n) { return open(false) && dom_.start_object(n); }
  bool start_array(size_t n) { return open(true) && dom_.start_array(n); }
  bool end_object() { return frames_.pop_back(), dom_.end_object(); }
  bool end_array() { return frames_.pop_back(), dom_.end_array(); }
  bool key(std::string& k) {
    frames_.back().key = k;
    if (!frames_.back().keys.insert(k).second) return stop("duplicate key (a later value would replace the first)");
    return dom_.key(k);
  }
  template <class E>
  bool parse_error(size_t pos, const std::string& t, const E& e) {
    syntax = e.what(), token = t, position = pos;
    return false;
  }

  // After a failed parse: the key path and what the reader refused ("" for
  // a syntax error), else nlohmann's message, the token and where it ended.
  std::string at, refused, syntax, token;
  size_t position = 0;

 private:
  struct Frame {
    bool array;
    size_t next = 0;  // arrays: elements so far
    std::string key;  // objects: the current key
    std::set<std::string> keys;
  };
  bool value() {
    if (!frames_.empty() && frames_.back().array) ++frames_.back().next;
    return true;
  }
  bool open(bool array) {
    value();
    if (frames_.size() >= kMaxDepth)
      return stop("nested deeper than " + std::to_string(kMaxDepth) + " arrays and objects");
    frames_.push_back({array, 0, {}, {}});
    return true;
  }
  bool stop(const std::string& why) {
    for (const Frame& f : frames_) {
      if (at.size() > 200) break;
      at = f.array ? item(at, f.next - 1) : sub(at, f.key);
    }
    refused = why;
    return false;
  }
  nlohmann::detail::json_sax_dom_parser<json> dom_;
  std::vector<Frame> frames_;
};

// Parses `text` (comments allowed in files); false with `r` telling why.
bool read_json(const std::string& text, Reader& r, bool comments) {
  return json::sax_parse(text, &r, json::input_format_t::json, true, comments);
}

// "line L, column C" of byte `pos` of `text`.
std::string line_column(const std::string& text, size_t pos) {
  pos = std::min(pos, text.size());
  const size_t line = 1 + size_t(std::count(text.begin(), text.begin() + std::ptrdiff_t(pos), '\n'));
  const size_t nl = text.rfind('\n', pos == 0 ? 0 : pos - 1);
  const size_t col = nl == std::string::npos || pos == 0 ? pos + 1 : pos - nl;
  return "line " + std::to_string(line) + ", column " + std::to_string(col);
}

// One "key.path=value" command-line override.
struct Override {
  std::string text, path;
};

class Parser {
 public:
  Parser(std::string file, soak_context* ctx) : file_(std::move(file)), ctx_(ctx) {}

  [[noreturn]] void fail(const std::string& key, const std::string& what, soak_status status = SOAK_ERROR_SCENE) const {
    std::string msg = file_ + ": " + (key.empty() ? "" : key + ": ") + what;
    for (const Override& o : overrides_)
      if (what.find("'" + clip(o.text) + "'") == std::string::npos &&
          (key == o.path || key.rfind(o.path + ".", 0) == 0 || key.rfind(o.path + "[", 0) == 0)) {
        msg += " (set by the override '" + clip(o.text) + "')";
        break;
      }
    throw SceneError(status, file_, key, msg);
  }

  void apply_override(json& root, const std::string& text);
  LoadedScene build(const json& root, const std::string& path);

 private:
  // ---- typed access; `path` is the key path of `j` ----
  void object(const json& j, const std::string& path, std::initializer_list<const char*> keys) const {
    if (!j.is_object()) fail(path, "expected an object, found " + found(j));
    for (auto it = j.begin(); it != j.end(); ++it) {
      bool known = false;
      std::string list;
      for (const char* k : keys) {
        known = known || it.key() == k;
        list += (list.empty() ? "" : ", ") + std::string(k);
      }
      if (!known) fail(sub(path, it.key()), "unknown key (" + (path.empty() ? "the scene" : path) + " takes " + list + ")");
    }
  }
  static const json* opt(const json& obj, const char* key) {
    auto it = obj.find(key);
    return it == obj.end() ? nullptr : &*it;
  }
  const json& req(const json& obj, const std::string& path, const char* key, const char* what) const {
    const json* j = opt(obj, key);
    if (!j) fail(sub(path, key), std::string("required key missing (") + what + ")");
    return *j;
  }
  double number(const json& j, const std::string& path) const {
    if (!j.is_number()) fail(path, "expected a number, found " + found(j));
    return j.get<double>();
  }
  float real(const json& j, const std::string& path) const {
    const double x = number(j, path);
    if (!(std::fabs(x) <= FLT_MAX)) fail(path, "the number " + j.dump() + " is out of the range of a float");
    return float(x);
  }
  float positive(const json& j, const std::string& path) const {
    const float x = real(j, path);
    if (!(x > 0)) fail(path, "must be > 0, found " + j.dump());
    return x;
  }
  uint32_t count(const json& j, const std::string& path) const {
    const double x = number(j, path);
    if (!(x >= 0 && x <= 4294967295.0 && std::floor(x) == x))
      fail(path, "expected a whole number >= 0, found " + j.dump());
    return uint32_t(x);
  }
  bool boolean(const json& j, const std::string& path) const {
    if (!j.is_boolean()) fail(path, "expected true or false, found " + found(j));
    return j.get<bool>();
  }
  std::string string(const json& j, const std::string& path) const {
    if (!j.is_string()) fail(path, "expected a string, found " + found(j));
    return j.get<std::string>();
  }
  void vec3(const json& j, const std::string& path, float* out) const {
    if (!j.is_array() || j.size() != 3) fail(path, "expected an array of 3 numbers, found " + found(j));
    for (size_t a = 0; a < 3; ++a) out[a] = real(j[a], item(path, a));
  }
  const json& array(const json& j, const std::string& path) const {
    if (!j.is_array()) fail(path, "expected an array, found " + found(j));
    return j;
  }
  // Optional members: untouched when absent.
  template <class F>
  void get(const json& obj, const std::string& path, const char* key, F&& f) const {
    if (const json* j = opt(obj, key)) f(*j, sub(path, key));
  }
  void get_real(const json& obj, const std::string& path, const char* key, float& out) const {
    get(obj, path, key, [&](const json& j, const std::string& p) { out = real(j, p); });
  }
  void get_count(const json& obj, const std::string& path, const char* key, uint32_t& out) const {
    get(obj, path, key, [&](const json& j, const std::string& p) { out = count(j, p); });
  }
  void get_vec3(const json& obj, const std::string& path, const char* key, float* out) const {
    get(obj, path, key, [&](const json& j, const std::string& p) { vec3(j, p, out); });
  }

  void parse_fluid(const json& f, double end_time);
  void parse_boundary(const json& b, const std::string& path);
  void parse_cloth(const json& c, const std::string& path);
  // "file", "scale" and "translate" of `obj` (at `path`): the mesh, scaled then moved
  Mesh mesh_file(const json& obj, const std::string& path) const;
  // a name of `names` (JSON strings), its index
  size_t choice(const json& j, const std::string& path, std::initializer_list<const char*> names) const;
  // A C API error: the element's key path (or, for the fluid, the scene's
  // own settings and a cloth's numbers, the key of the field the core's
  // message starts with) and the core's message.
  using Fields = std::initializer_list<std::pair<const char*, const char*>>;
  void check(soak_status s, const std::string& key, Fields fields = {}) const {
    std::vector<std::pair<std::string, std::string>> v;
    for (const auto& f : fields) v.emplace_back(f.first, f.second);
    check(s, key, v);
  }
  void check(soak_status s, const std::string& key,
             const std::vector<std::pair<std::string, std::string>>& fields) const {
    if (s >= 0) return;
    const std::string msg = soak_context_last_error(ctx_);
    std::string at = key;
    for (const auto& f : fields)
      if (msg.find(": " + f.first + " ") != std::string::npos) {
        at = f.second;
        break;
      }
    fail(at, msg, s);
  }

  std::string file_;
  soak_context* ctx_;
  std::vector<Override> overrides_;
  fs::path dir_;  // the scene file's folder: mesh files are relative to it

  struct Boundary {
    std::string label;
    soak_boundary_desc desc;
    Mesh mesh;
  };
  template <class D>
  struct Labeled {
    std::string label;
    D desc;
  };
  struct Cloth {
    std::string label;
    soak_cloth_desc desc;
    Mesh mesh;
    std::vector<uint32_t> pins;
    // the JSON key of each field the core may name in its message
    std::vector<std::pair<std::string, std::string>> fields;
    bool porous = false;  // "porous" given: liquid inside it (soak_scene_set_cloth_porous)
    soak_porous_desc porous_desc;
    std::vector<std::pair<std::string, std::string>> porous_fields;
    std::vector<Labeled<soak_reservoir_desc>> reservoirs;  // porous.reservoirs
    bool emission = false;  // porous.emission given (soak_scene_set_cloth_emission)
    soak_emission_desc emission_desc;
    bool wet = false;  // porous.wet_contact given (soak_scene_set_cloth_wet_contact)
    soak_wet_contact_desc wet_desc;
    bool darcy = false;  // porous.darcy given (soak_scene_set_cloth_darcy)
    soak_darcy_desc darcy_desc;
    std::vector<Labeled<soak_pin_motion_desc>> pin_motion{};  // pin_motion[i]
  };
  soak_scene_desc scene_{};
  bool has_fluid_ = false;
  soak_fluid_desc fluid_{};
  bool has_domain_ = false;
  std::vector<Labeled<soak_fluid_block_desc>> blocks_;
  std::vector<Labeled<soak_emitter_desc>> emitters_;
  std::vector<Boundary> boundaries_;
  std::vector<Cloth> cloths_;
};

// ---- overrides --------------------------------------------------------------

void Parser::apply_override(json& root, const std::string& text) {
  const size_t eq = text.find('=');
  const std::string path = text.substr(0, eq == std::string::npos ? 0 : eq);
  auto bad = [&](const std::string& why) {
    throw SceneError(SOAK_ERROR_INVALID_ARGUMENT, file_, path,
                     file_ + ": override '" + clip(text) + "': " + why + " (expected key.path=value, e.g. fluid.blocks[0].max=[1,1,1])");
  };
  if (eq == std::string::npos) bad("no '='");
  if (path.empty()) bad("no key path before '='");
  if (path.size() > kMaxPathChars)
    bad("the key path has " + std::to_string(path.size()) + " characters, more than " + std::to_string(kMaxPathChars));

  // key.path[index]... -> segments
  struct Seg {
    std::string key;
    bool index;
    size_t i;
  };
  std::vector<Seg> segs;
  size_t p = 0;
  auto name_char = [](char c) { return std::isalnum(static_cast<unsigned char>(c)) || c == '_' || c == '-'; };
  while (p < path.size()) {
    if (segs.size() == kMaxPathSegments)
      bad("the key path has more than " + std::to_string(kMaxPathSegments) + " keys and indices");
    if (path[p] == '[') {
      const size_t close = path.find(']', p);
      const std::string digits = path.substr(p + 1, close == std::string::npos ? 0 : close - p - 1);
      if (segs.empty() || close == std::string::npos || digits.empty() ||
          digits.find_first_not_of("0123456789") != std::string::npos || digits.size() > 9)
        bad("bad index at character " + std::to_string(p + 1) + " of the key path");
      segs.push_back({"", true, size_t(std::stoul(digits))});
      p = close + 1;
    } else {
      if (!segs.empty()) {
        if (path[p] != '.') bad("expected '.' or '[' at character " + std::to_string(p + 1) + " of the key path");
        ++p;
      }
      const size_t start = p;
      while (p < path.size() && name_char(path[p])) ++p;
      if (p == start) bad("empty or bad key at character " + std::to_string(p + 1) + " of the key path");
      segs.push_back({path.substr(start, p - start), false, 0});
    }
  }

  const std::string raw = text.substr(eq + 1);
  json value;
  Reader reader(value);
  if (!read_json(raw, reader, false)) {
    if (!reader.refused.empty()) bad("the value: " + (reader.at.empty() ? "" : reader.at + ": ") + reader.refused);
    if (reader.syntax.find("out_of_range") != std::string::npos)
      bad("the number " + clip(reader.token) + " is beyond the range of a double");
    value = raw;  // not JSON: a string
  }

  overrides_.push_back({text, path});
  json* node = &root;
  std::string at;
  for (size_t s = 0; s < segs.size(); ++s) {
    const bool last = s + 1 == segs.size();
    const Seg& g = segs[s];
    const std::string ov = "the override '" + clip(text) + "' ";
    if (g.index) {
      if (!node->is_array()) fail(at, ov + "indexes " + found(*node) + ", not an array");
      at = item(at, g.i);
      if (g.i >= node->size())
        fail(at, ov + "indexes a missing array element (the array has " + std::to_string(node->size()) + ")");
      node = &(*node)[g.i];
    } else {
      if (!node->is_object()) fail(at, ov + "goes into " + found(*node) + ", not an object");
      at = sub(at, g.key);
      if (!node->contains(g.key)) {
        if (!last && segs[s + 1].index) fail(at, ov + "indexes a missing array (the scene has no " + at + ")");
        (*node)[g.key] = json::object();  // a new key: checked like any other
      }
      node = &(*node)[g.key];
    }
    if (last) *node = value;
  }
}

// ---- the scene --------------------------------------------------------------

void Parser::parse_fluid(const json& f, double end_time) {
  const std::string P = "fluid";
  object(f, P, {"particle_radius", "rest_density", "solver", "viscosity", "surface_tension", "adhesion",
                "boundary_spacing", "capacity", "blocks", "emitters"});
  soak_fluid_desc& d = fluid_;
  soak_fluid_desc_init(&d);
  get(f, P, "particle_radius", [&](const json& j, const std::string& p) { d.particle_radius = positive(j, p); });
  get(f, P, "rest_density", [&](const json& j, const std::string& p) { d.rest_density = positive(j, p); });
  get_real(f, P, "surface_tension", d.surface_tension);
  get_real(f, P, "adhesion", d.adhesion);
  get_real(f, P, "boundary_spacing", d.boundary_spacing);
  get_count(f, P, "capacity", d.capacity);
  get(f, P, "solver", [&](const json& s, const std::string& sp) {
    object(s, sp, {"density_tolerance", "divergence_tolerance", "divergence_rate", "min_iterations",
                   "max_iterations", "divergence_solve", "warm_start", "warm_start_scale", "projected_jacobi",
                   "max_unconverged_steps", "max_speed"});
    get_real(s, sp, "warm_start_scale", d.warm_start_scale);
    get_real(s, sp, "projected_jacobi", d.projected_jacobi);
    get_real(s, sp, "density_tolerance", d.density_tolerance);
    get_real(s, sp, "divergence_tolerance", d.divergence_tolerance);
    get_real(s, sp, "divergence_rate", d.divergence_rate);
    get_count(s, sp, "min_iterations", d.min_iterations);
    get_count(s, sp, "max_iterations", d.max_iterations);
    get_count(s, sp, "max_unconverged_steps", d.max_unconverged_steps);
    get_real(s, sp, "max_speed", d.max_speed);
    get(s, sp, "divergence_solve", [&](const json& j, const std::string& p) {
      if (!boolean(j, p)) d.flags |= SOAK_FLUID_NO_DIVERGENCE_SOLVE;
    });
    get(s, sp, "warm_start", [&](const json& j, const std::string& p) {
      if (!boolean(j, p)) d.flags |= SOAK_FLUID_NO_WARM_START;
    });
  });
  get(f, P, "viscosity", [&](const json& v, const std::string& vp) {
    object(v, vp, {"xsph", "kinematic", "boundary"});
    get_real(v, vp, "xsph", d.xsph);
    get_real(v, vp, "kinematic", d.viscosity);
    get_real(v, vp, "boundary", d.boundary_viscosity);
  });

  get(f, P, "blocks", [&](const json& arr, const std::string& ap) {
    for (size_t i = 0; i < array(arr, ap).size(); ++i) {
      const json& b = arr[i];
      const std::string bp = item(ap, i);
      object(b, bp, {"min", "max", "velocity"});
      Labeled<soak_fluid_block_desc> x{bp, {}};
      soak_fluid_block_desc_init(&x.desc);
      vec3(req(b, bp, "min", "an array of 3 numbers, m"), sub(bp, "min"), x.desc.min);
      vec3(req(b, bp, "max", "an array of 3 numbers, m"), sub(bp, "max"), x.desc.max);
      get_vec3(b, bp, "velocity", x.desc.velocity);
      blocks_.push_back(std::move(x));
    }
  });
  get(f, P, "emitters", [&](const json& arr, const std::string& ap) {
    for (size_t i = 0; i < array(arr, ap).size(); ++i) {
      const json& e = arr[i];
      const std::string ep = item(ap, i);
      object(e, ep, {"position", "direction", "radius", "speed", "start", "end"});
      Labeled<soak_emitter_desc> x{ep, {}};
      soak_emitter_desc& d = x.desc;
      soak_emitter_desc_init(&d);
      vec3(req(e, ep, "position", "an array of 3 numbers, m"), sub(ep, "position"), d.position);
      vec3(req(e, ep, "direction", "an array of 3 numbers"), sub(ep, "direction"), d.direction);
      d.radius = positive(req(e, ep, "radius", "a number > 0, m"), sub(ep, "radius"));
      d.speed = positive(req(e, ep, "speed", "a number > 0, m/s"), sub(ep, "speed"));
      d.end_time = float(end_time);
      get_real(e, ep, "start", d.start_time);
      get_real(e, ep, "end", d.end_time);
      emitters_.push_back(std::move(x));
    }
  });
  if (blocks_.empty() && emitters_.empty())
    fail(P, "empty fluid: no blocks and no emitters (give fluid.blocks or fluid.emitters at least one element)");
}

Mesh Parser::mesh_file(const json& obj, const std::string& path) const {
  const std::string fp = sub(path, "file");
  const std::string name = string(req(obj, path, "file", "a path relative to the scene file's folder"), fp);
  if (name.empty()) fail(fp, "expected a mesh file name, found an empty string");
  float scale[3] = {1, 1, 1}, shift[3] = {0, 0, 0};
  get(obj, path, "scale", [&](const json& j, const std::string& p) {
    if (j.is_number()) {
      scale[0] = scale[1] = scale[2] = positive(j, p);
    } else {
      vec3(j, p, scale);
      for (size_t a = 0; a < 3; ++a)
        if (!(scale[a] > 0)) fail(item(p, a), "must be > 0, found " + j[a].dump());
    }
  });
  get_vec3(obj, path, "translate", shift);
  const fs::path file = fs::path(name).is_absolute() ? fs::path(name) : dir_ / name;
  Mesh mesh;
  try {
    mesh = load_mesh(file.lexically_normal().string());
  } catch (const MeshError& e) {
    fail(fp, e.what(), e.missing ? SOAK_ERROR_IO : SOAK_ERROR_SCENE);
  }
  for (size_t i = 0; i < mesh.vertices.size(); ++i) mesh.vertices[i] = mesh.vertices[i] * scale[i % 3] + shift[i % 3];
  return mesh;
}

void Parser::parse_boundary(const json& b, const std::string& bp) {
  if (!b.is_object()) fail(bp, "expected an object, found " + found(b));
  const std::string type = string(req(b, bp, "type", "\"box\", \"sphere\", \"plane\" or \"mesh\""), sub(bp, "type"));
  Boundary x{bp, {}, {}};
  soak_boundary_desc& d = x.desc;
  soak_boundary_desc_init(&d);
  const char* v3 = "an array of 3 numbers, m";
  if (type == "box") {
    object(b, bp, {"type", "min", "max", "container"});
    d.shape = SOAK_SHAPE_BOX;
    vec3(req(b, bp, "min", v3), sub(bp, "min"), d.min);
    vec3(req(b, bp, "max", v3), sub(bp, "max"), d.max);
    get(b, bp, "container", [&](const json& j, const std::string& p) {
      if (boolean(j, p)) d.flags |= SOAK_BOUNDARY_CONTAINER;
    });
  } else if (type == "sphere") {
    object(b, bp, {"type", "center", "radius"});
    d.shape = SOAK_SHAPE_SPHERE;
    vec3(req(b, bp, "center", v3), sub(bp, "center"), d.center);
    d.radius = positive(req(b, bp, "radius", "a number > 0, m"), sub(bp, "radius"));
  } else if (type == "plane") {
    object(b, bp, {"type", "origin", "u", "v"});
    d.shape = SOAK_SHAPE_PLANE;
    vec3(req(b, bp, "origin", v3), sub(bp, "origin"), d.origin);
    vec3(req(b, bp, "u", v3), sub(bp, "u"), d.u);
    vec3(req(b, bp, "v", v3), sub(bp, "v"), d.v);
  } else if (type == "mesh") {
    object(b, bp, {"type", "file", "scale", "translate"});
    d.shape = SOAK_SHAPE_MESH;
    x.mesh = mesh_file(b, bp);
  } else {
    fail(sub(bp, "type"), "expected \"box\", \"sphere\", \"plane\" or \"mesh\", found " + found(b["type"]));
  }
  boundaries_.push_back(std::move(x));
}

size_t Parser::choice(const json& j, const std::string& path, std::initializer_list<const char*> names) const {
  std::string list;
  size_t i = 0;
  for (const char* k : names) {
    list += std::string(i == 0 ? "" : i + 1 == names.size() ? " or " : ", ") + "\"" + k + "\"";
    ++i;
  }
  if (j.is_string()) {
    i = 0;
    for (const char* k : names) {
      if (j.get<std::string>() == k) return i;
      ++i;
    }
  }
  fail(path, "expected " + list + ", found " + found(j));
}

void Parser::parse_cloth(const json& c, const std::string& cp) {
  object(c, cp, {"integrator", "coupling", "grid", "mesh", "areal_density", "stiffness", "damping", "substeps", "xpbd_iterations",
                 "thickness", "friction", "self_collision", "pins", "pin_motion", "porous"});
  Cloth x{cp, {}, {}, {}, {}, false, {}, {}, {}, false, {}, false, {}, false, {}};
  soak_cloth_desc& d = x.desc;
  soak_cloth_desc_init(&d);
  get(c, cp, "integrator", [&](const json& j, const std::string& p) {
    d.integrator = soak_cloth_integrator(choice(j, p, {"explicit", "xpbd", "implicit"}));  // 0, 1, 2: the enum's values
  });
  get(c, cp, "coupling", [&](const json& j, const std::string& p) {
    static const soak_cloth_coupling modes[] = {SOAK_CLOTH_COUPLING_WEAK, SOAK_CLOTH_COUPLING_STRONG,
                                                SOAK_CLOTH_COUPLING_AUTO};
    d.coupling = modes[choice(j, p, {"weak", "strong", "auto"})];
  });

  // the sheet: a generated grid or a mesh file, exactly one
  const json* grid = opt(c, "grid");
  const json* mesh = opt(c, "mesh");
  if (grid && mesh) fail(cp, "has both \"grid\" and \"mesh\": give exactly one (a generated grid or a mesh file)");
  if (!grid && !mesh)
    fail(cp, "has neither \"grid\" nor \"mesh\": give exactly one (a generated grid or a mesh file)");
  size_t node_count = 0;
  if (grid) {
    const std::string gp = sub(cp, "grid");
    object(*grid, gp, {"origin", "u", "v", "nodes"});
    vec3(req(*grid, gp, "origin", "an array of 3 numbers, m"), sub(gp, "origin"), d.origin);
    vec3(req(*grid, gp, "u", "an array of 3 numbers, m: the side the first index runs along"), sub(gp, "u"), d.u);
    vec3(req(*grid, gp, "v", "an array of 3 numbers, m: the side the second index runs along"), sub(gp, "v"), d.v);
    auto len = [](const float* a) {
      return std::sqrt(double(a[0]) * a[0] + double(a[1]) * a[1] + double(a[2]) * a[2]);
    };
    if (!(len(d.u) > 0)) fail(sub(gp, "u"), "must be non-zero, found " + vec_text(d.u));
    if (!(len(d.v) > 0)) fail(sub(gp, "v"), "must be non-zero, found " + vec_text(d.v));
    const float cr[3] = {d.u[1] * d.v[2] - d.u[2] * d.v[1], d.u[2] * d.v[0] - d.u[0] * d.v[2],
                         d.u[0] * d.v[1] - d.u[1] * d.v[0]};
    if (!(len(cr) > 1e-6 * len(d.u) * len(d.v)))
      fail(gp, "u " + vec_text(d.u) + " and v " + vec_text(d.v) + " are parallel: the grid has no area");
    const std::string np = sub(gp, "nodes");
    const char* nodes_what = "an array of 2 whole numbers >= 2: nodes along u, nodes along v";
    const json& n = req(*grid, gp, "nodes", nodes_what);
    if (!n.is_array() || n.size() != 2) fail(np, std::string("expected ") + nodes_what + ", found " + found(n));
    uint32_t nn[2];
    for (size_t a = 0; a < 2; ++a) {
      const double k = n[a].is_number() ? n[a].get<double>() : 0;
      if (!n[a].is_number() || !(k >= 2 && k <= 4294967295.0 && std::floor(k) == k))
        fail(item(np, a), "expected a whole number >= 2 (a side has at least 2 nodes), found " + found(n[a]));
      nn[a] = uint32_t(k);
    }
    if (uint64_t(nn[0]) * nn[1] > (uint64_t(1) << 26))
      fail(np, "more than 2^26 nodes (" + std::to_string(nn[0]) + " x " + std::to_string(nn[1]) + ")");
    d.grid_nu = nn[0], d.grid_nv = nn[1];
    node_count = size_t(nn[0]) * nn[1];
  } else {
    const std::string mp = sub(cp, "mesh");
    object(*mesh, mp, {"file", "scale", "translate"});
    x.mesh = mesh_file(*mesh, mp);
    node_count = x.mesh.vertex_count();
  }
  // node n's position as the library makes it (a grid: make_grid_mesh in
  // lib/stages/cloth.cpp, row-major j * nu + i)
  auto node = [&](size_t n, float* out) {
    if (!grid) {
      for (int k = 0; k < 3; ++k) out[k] = x.mesh.vertices[3 * n + k];
      return;
    }
    const size_t i = n % d.grid_nu, j = n / d.grid_nu;
    const double a = double(i) / (d.grid_nu - 1), b = double(j) / (d.grid_nv - 1);
    for (int k = 0; k < 3; ++k) out[k] = float(d.origin[k] + a * d.u[k] + b * d.v[k]);
  };

  auto nonnegative = [&](const json& j, const std::string& p) {
    const float v = real(j, p);
    if (!(v >= 0)) fail(p, "must be >= 0, found " + j.dump());
    return v;
  };
  auto at_least_one = [&](const json& j, const std::string& p) {
    const double k = j.is_number() ? j.get<double>() : 0;
    if (!j.is_number() || !(k >= 1 && k <= 4294967295.0 && std::floor(k) == k))
      fail(p, "expected a whole number >= 1, found " + found(j));
    return uint32_t(k);
  };
  get(c, cp, "areal_density", [&](const json& j, const std::string& p) { d.areal_density = positive(j, p); });
  get(c, cp, "stiffness", [&](const json& s, const std::string& sp) {
    object(s, sp, {"stretch", "shear", "bend"});
    get(s, sp, "stretch", [&](const json& j, const std::string& p) { d.k_stretch = nonnegative(j, p); });
    get(s, sp, "shear", [&](const json& j, const std::string& p) { d.k_shear = nonnegative(j, p); });
    get(s, sp, "bend", [&](const json& j, const std::string& p) { d.k_bend = nonnegative(j, p); });
  });
  get(c, cp, "damping", [&](const json& s, const std::string& sp) {
    object(s, sp, {"spring", "air"});
    get(s, sp, "spring", [&](const json& j, const std::string& p) { d.spring_damping = nonnegative(j, p); });
    get(s, sp, "air", [&](const json& j, const std::string& p) { d.air_damping = nonnegative(j, p); });
  });
  get(c, cp, "substeps", [&](const json& j, const std::string& p) { d.substeps = at_least_one(j, p); });
  get(c, cp, "xpbd_iterations", [&](const json& j, const std::string& p) { d.xpbd_iterations = at_least_one(j, p); });
  get(c, cp, "thickness", [&](const json& j, const std::string& p) { d.thickness = nonnegative(j, p); });
  get(c, cp, "friction", [&](const json& j, const std::string& p) { d.friction = nonnegative(j, p); });
  get(c, cp, "self_collision", [&](const json& j, const std::string& p) { d.self_distance = nonnegative(j, p); });

  get(c, cp, "pin_motion", [&](const json& arr, const std::string& ap) {
    for (size_t i = 0; i < array(arr, ap).size(); ++i) {
      const std::string mp = item(ap, i);
      const json& m = arr[i];
      object(m, mp, {"start", "end", "velocity"});
      Labeled<soak_pin_motion_desc> d;
      d.label = mp;
      soak_pin_motion_desc_init(&d.desc);
      d.desc.start = real(req(m, mp, "start", "s"), sub(mp, "start"));
      d.desc.end = real(req(m, mp, "end", "s"), sub(mp, "end"));
      vec3(req(m, mp, "velocity", "an array of 3 numbers, m/s"), sub(mp, "velocity"), d.desc.velocity);
      x.pin_motion.push_back(d);
    }
  });
  get(c, cp, "pins", [&](const json& pj, const std::string& pp) {
    object(pj, pp, {"preset", "nodes", "box"});
    get(pj, pp, "preset", [&](const json& j, const std::string& p) {
      static const soak_cloth_pins presets[] = {SOAK_CLOTH_PIN_NONE, SOAK_CLOTH_PIN_CORNERS, SOAK_CLOTH_PIN_TOP_CORNERS,
                                                SOAK_CLOTH_PIN_TOP_EDGE, SOAK_CLOTH_PIN_ALL_EDGES};
      d.pin_preset = presets[choice(j, p, {"none", "corners", "top_corners", "top_edge", "all_edges"})];
      if (!grid && d.pin_preset != SOAK_CLOTH_PIN_NONE)
        fail(p, "the preset \"" + j.get<std::string>() +
                    "\" needs a generated grid (\"grid\"); pin a mesh cloth with pins.nodes or pins.box");
    });
    get(pj, pp, "nodes", [&](const json& arr, const std::string& ap) {
      for (size_t i = 0; i < array(arr, ap).size(); ++i) {
        const uint32_t k = count(arr[i], item(ap, i));
        if (k >= node_count)
          fail(item(ap, i), "node " + std::to_string(k) + " does not exist (the cloth has " +
                                std::to_string(node_count) + " nodes, 0 to " + std::to_string(node_count - 1) + ")");
        x.pins.push_back(k);
      }
    });
    get(pj, pp, "box", [&](const json& b, const std::string& bp) {
      object(b, bp, {"min", "max"});
      vec3(req(b, bp, "min", "an array of 3 numbers, m"), sub(bp, "min"), d.pin_box_min);
      vec3(req(b, bp, "max", "an array of 3 numbers, m"), sub(bp, "max"), d.pin_box_max);
      const float *lo = d.pin_box_min, *hi = d.pin_box_max;
      bool point = true;
      for (int a = 0; a < 3; ++a) {
        if (!(lo[a] <= hi[a]))
          fail(bp, "min must not exceed max on any axis (axis " + std::to_string(a) + ": " + num_text(lo[a]) + " > " +
                       num_text(hi[a]) + ")");
        point = point && lo[a] == hi[a];
      }
      if (point) fail(bp, "min and max are the same point: the box is empty (pin single nodes with pins.nodes)");
      size_t held = 0;
      for (size_t i = 0; i < node_count && !held; ++i) {
        float q[3];
        node(i, q);
        bool in = true;
        for (int a = 0; a < 3; ++a) in = in && q[a] >= lo[a] && q[a] <= hi[a];
        held += in;
      }
      if (!held)
        fail(bp, "holds no node of the cloth: " + vec_text(lo) + " to " + vec_text(hi) +
                     " (the box is inclusive; it pins the nodes inside it)");
    });
  });

  x.fields = {{"areal_density", sub(cp, "areal_density")},
              {"k_stretch", sub(cp, "stiffness.stretch")},
              {"k_shear", sub(cp, "stiffness.shear")},
              {"k_bend", sub(cp, "stiffness.bend")},
              {"spring_damping", sub(cp, "damping.spring")},
              {"air_damping", sub(cp, "damping.air")},
              {"substeps", sub(cp, "substeps")},
              {"xpbd_iterations", sub(cp, "xpbd_iterations")},
              {"thickness", sub(cp, "thickness")},
              {"friction", sub(cp, "friction")},
              {"self_distance", sub(cp, "self_collision")}};
  get(c, cp, "porous", [&](const json& j, const std::string& pp) {
    object(j, pp, {"thickness", "pore_fraction", "diffusivity", "drift_speed", "initial_saturation",
                   "absorption_rate", "s_max", "pressure_coefficient", "min_mass_fraction", "absorb_side",
                   "capacity", "reservoirs", "emission", "wet_contact", "darcy"});
    soak_porous_desc& q = x.porous_desc;
    soak_porous_desc_init(&q);
    x.porous = true;
    get(j, pp, "thickness", [&](const json& v, const std::string& p) { q.thickness = positive(v, p); });
    get(j, pp, "pore_fraction", [&](const json& v, const std::string& p) { q.pore_fraction = positive(v, p); });
    get(j, pp, "diffusivity", [&](const json& v, const std::string& p) { q.diffusivity = nonnegative(v, p); });
    get(j, pp, "drift_speed", [&](const json& v, const std::string& p) { q.drift_speed = nonnegative(v, p); });
    get(j, pp, "initial_saturation",
        [&](const json& v, const std::string& p) { q.initial_saturation = nonnegative(v, p); });
    get(j, pp, "absorption_rate", [&](const json& v, const std::string& p) { q.absorption_rate = nonnegative(v, p); });
    get(j, pp, "s_max", [&](const json& v, const std::string& p) { q.s_max = positive(v, p); });
    get(j, pp, "pressure_coefficient",
        [&](const json& v, const std::string& p) { q.pressure_coefficient = nonnegative(v, p); });
    get(j, pp, "min_mass_fraction", [&](const json& v, const std::string& p) { q.min_mass_fraction = positive(v, p); });
    get(j, pp, "absorb_side", [&](const json& v, const std::string& p) {
      const std::string side = string(v, p);
      if (side == "literal")
        q.absorb_side = SOAK_ABSORB_SIDE_LITERAL;
      else if (side == "inflow")
        q.absorb_side = SOAK_ABSORB_SIDE_INFLOW;
      else
        fail(p, "must be \"literal\" or \"inflow\", found \"" + side + "\"");
    });
    get(j, pp, "capacity", [&](const json& v, const std::string& p) {
      const std::string mode = string(v, p);
      if (mode == "physical")
        q.capacity_mode = SOAK_POROUS_CAPACITY_PHYSICAL;
      else if (mode == "paper")
        q.capacity_mode = SOAK_POROUS_CAPACITY_PAPER;
      else
        fail(p, "must be \"physical\" or \"paper\", found \"" + mode + "\"");
    });
    get(j, pp, "emission", [&](const json& e, const std::string& ep) {
      object(e, ep, {"cone_angle", "max_mass_fraction", "fresh_steps"});
      soak_emission_desc& d = x.emission_desc;
      soak_emission_desc_init(&d);
      x.emission = true;
      get(e, ep, "cone_angle", [&](const json& v, const std::string& p) {
        d.cone_angle = positive(v, p);
        if (!(d.cone_angle < 90.0f)) fail(p, "must be < 90 degrees, found " + v.dump());
      });
      get(e, ep, "max_mass_fraction", [&](const json& v, const std::string& p) {
        d.max_mass_fraction = positive(v, p);
        if (!(d.max_mass_fraction <= 1.0f)) fail(p, "must be <= 1, found " + v.dump());
      });
      get(e, ep, "fresh_steps", [&](const json& v, const std::string& p) { d.fresh_steps = count(v, p); });
    });
    get(j, pp, "darcy", [&](const json& e, const std::string& ep) {
      object(e, ep, {"permeability", "viscosity"});
      soak_darcy_desc& d = x.darcy_desc;
      soak_darcy_desc_init(&d);
      x.darcy = true;
      req(e, ep, "permeability", "a number, m^2 (woven fabric ~1e-12 to 1e-10)");
      get(e, ep, "permeability", [&](const json& v, const std::string& p) { d.permeability = positive(v, p); });
      get(e, ep, "viscosity", [&](const json& v, const std::string& p) { d.viscosity = positive(v, p); });
    });
    get(j, pp, "wet_contact", [&](const json& e, const std::string& ep) {
      object(e, ep, {"friction", "saturation_half", "adhesion_pressure", "adhesion_reach"});
      soak_wet_contact_desc& d = x.wet_desc;
      soak_wet_contact_desc_init(&d);
      x.wet = true;
      get(e, ep, "friction", [&](const json& v, const std::string& p) { d.friction_wet = nonnegative(v, p); });
      get(e, ep, "saturation_half", [&](const json& v, const std::string& p) {
        d.saturation_half = positive(v, p);
        if (!(d.saturation_half < 1.0f)) fail(p, "must be < 1, found " + v.dump());
      });
      get(e, ep, "adhesion_pressure",
          [&](const json& v, const std::string& p) { d.adhesion_pressure = nonnegative(v, p); });
      get(e, ep, "adhesion_reach", [&](const json& v, const std::string& p) { d.adhesion_reach = nonnegative(v, p); });
    });
    get(j, pp, "reservoirs", [&](const json& arr, const std::string& ap) {
      for (size_t i = 0; i < array(arr, ap).size(); ++i) {
        const std::string rp = item(ap, i);
        const json& r = arr[i];
        object(r, rp, {"box", "saturation"});
        Labeled<soak_reservoir_desc> d;
        d.label = rp;
        soak_reservoir_desc_init(&d.desc);
        const json& b = req(r, rp, "box", "an object with min and max, m");
        const std::string bp = sub(rp, "box");
        object(b, bp, {"min", "max"});
        vec3(req(b, bp, "min", "an array of 3 numbers, m"), sub(bp, "min"), d.desc.box_min);
        vec3(req(b, bp, "max", "an array of 3 numbers, m"), sub(bp, "max"), d.desc.box_max);
        get(r, rp, "saturation", [&](const json& v, const std::string& p) { d.desc.saturation = nonnegative(v, p); });
        x.reservoirs.push_back(d);
      }
    });
    x.porous_fields = {{"thickness", sub(pp, "thickness")},
                       {"pore_fraction", sub(pp, "pore_fraction")},
                       {"diffusivity", sub(pp, "diffusivity")},
                       {"drift_speed", sub(pp, "drift_speed")},
                       {"initial_saturation", sub(pp, "initial_saturation")},
                       {"absorption_rate", sub(pp, "absorption_rate")},
                       {"s_max", sub(pp, "s_max")},
                       {"pressure_coefficient", sub(pp, "pressure_coefficient")},
                       {"min_mass_fraction", sub(pp, "min_mass_fraction")},
                       {"absorb_side", sub(pp, "absorb_side")},
                       {"capacity_mode", sub(pp, "capacity")}};
  });
  cloths_.push_back(std::move(x));
}

LoadedScene Parser::build(const json& root, const std::string& path) {
  dir_ = fs::path(path).parent_path();
  object(root, "", {"name", "description", "gravity", "domain", "time", "run", "max_particles", "fluid", "boundaries",
                    "cloths", "cloth_contact"});
  LoadedScene out;
  out.path = path;
  out.name = fs::path(path).stem().string();
  get(root, "", "name", [&](const json& j, const std::string& p) {
    out.name = string(j, p);
    if (out.name.empty()) fail(p, "expected a name, found an empty string");
  });
  get(root, "", "description", [&](const json& j, const std::string& p) { string(j, p); });

  soak_scene_desc_init(&scene_);
  get_vec3(root, "", "gravity", scene_.gravity);
  get(root, "", "max_particles", [&](const json& j, const std::string& p) {
    const uint32_t n = count(j, p);
    if (n == 0) fail(p, "must be >= 1, found 0 (leave it out for the default, 10000000)");
    scene_.max_particles = n;
  });
  get(root, "", "domain", [&](const json& j, const std::string& p) {
    object(j, p, {"min", "max"});
    vec3(req(j, p, "min", "an array of 3 numbers, m"), sub(p, "min"), scene_.domain_min);
    vec3(req(j, p, "max", "an array of 3 numbers, m"), sub(p, "max"), scene_.domain_max);
    for (int a = 0; a < 3; ++a)
      if (!(scene_.domain_min[a] < scene_.domain_max[a]))
        fail(p, "min must be below max on every axis (axis " + std::to_string(a) + ": " +
                    num_text(scene_.domain_min[a]) + " >= " + num_text(scene_.domain_max[a]) + ")");
    has_domain_ = true;
  });
  get(root, "", "time", [&](const json& j, const std::string& p) {
    object(j, p, {"dt", "cfl", "min_dt"});
    get(j, p, "dt", [&](const json& v, const std::string& vp) { scene_.time_step = positive(v, vp); });
    get_real(j, p, "cfl", scene_.cfl);
    get_real(j, p, "min_dt", scene_.min_time_step);
  });
  get(root, "", "run", [&](const json& j, const std::string& p) {
    object(j, p, {"end", "fps", "checkpoint_every"});
    get(j, p, "end", [&](const json& v, const std::string& vp) { out.run.end_time = positive(v, vp); });
    get(j, p, "fps", [&](const json& v, const std::string& vp) { out.run.frame_interval = 1.0 / positive(v, vp); });
    get_count(j, p, "checkpoint_every", out.run.checkpoint_every);
  });
  get(root, "", "fluid", [&](const json& j, const std::string&) {
    parse_fluid(j, out.run.end_time);
    has_fluid_ = true;
  });
  get(root, "", "cloths", [&](const json& arr, const std::string& ap) {
    for (size_t i = 0; i < array(arr, ap).size(); ++i) parse_cloth(arr[i], item(ap, i));
  });
  if (!has_fluid_ && cloths_.empty())
    fail("fluid", "required key missing: the scene has neither fluid nor cloth (give \"fluid\" with blocks or "
                  "emitters, or \"cloths\" with at least one element)");
  bool contact = false;
  soak_cloth_contact_desc contact_desc;
  soak_cloth_contact_desc_init(&contact_desc);
  get(root, "", "cloth_contact", [&](const json& j, const std::string& p) {
    object(j, p, {"distance"});
    contact_desc.distance = positive(req(j, p, "distance", "a number > 0, m"), sub(p, "distance"));
    contact = true;
  });
  get(root, "", "boundaries", [&](const json& arr, const std::string& ap) {
    for (size_t i = 0; i < array(arr, ap).size(); ++i) parse_boundary(arr[i], item(ap, i));
  });

  if (has_domain_) {
    const float *lo = scene_.domain_min, *hi = scene_.domain_max;
    const std::string dom = "domain " + vec_text(lo) + " to " + vec_text(hi);
    for (const auto& b : blocks_) {
      bool meets = true;
      for (int a = 0; a < 3; ++a) meets = meets && b.desc.min[a] < hi[a] && b.desc.max[a] > lo[a];
      if (!meets)
        fail(b.label, "domain excludes all fluid of this block: " + vec_text(b.desc.min) + " to " +
                          vec_text(b.desc.max) + " lies outside the " + dom);
    }
    for (const auto& e : emitters_) {
      bool inside = true;
      for (int a = 0; a < 3; ++a) inside = inside && e.desc.position[a] > lo[a] && e.desc.position[a] < hi[a];
      if (!inside)
        fail(sub(e.label, "position"), "domain excludes all fluid of this emitter: " + vec_text(e.desc.position) +
                                           " lies outside the " + dom);
    }
  }

  // Everything parsed: build it through the C API.
  check(soak_scene_create(ctx_, &scene_, &out.scene), "",
        {{"gravity", "gravity"}, {"time_step", "time.dt"}, {"cfl", "time.cfl"}, {"min_time_step", "time.min_dt"}});
  if (has_fluid_)
    check(soak_scene_set_fluid(out.scene, &fluid_), "fluid",
          {{"particle_radius", "fluid.particle_radius"},
           {"rest_density", "fluid.rest_density"},
           {"density_tolerance", "fluid.solver.density_tolerance"},
           {"divergence_tolerance", "fluid.solver.divergence_tolerance"},
           {"divergence_rate", "fluid.solver.divergence_rate"},
           {"projected_jacobi", "fluid.solver.projected_jacobi"},
           {"warm_start_scale", "fluid.solver.warm_start_scale"},
           {"max_speed", "fluid.solver.max_speed"},
           {"max_unconverged_steps", "fluid.solver.max_unconverged_steps"},
           {"xsph", "fluid.viscosity.xsph"},
           {"viscosity", "fluid.viscosity.kinematic"},
           {"boundary_viscosity", "fluid.viscosity.boundary"},
           {"surface_tension", "fluid.surface_tension"},
           {"adhesion", "fluid.adhesion"},
           {"boundary_spacing", "fluid.boundary_spacing"}});
  for (auto& b : boundaries_) {
    b.desc.label = b.label.c_str();
    if (b.desc.shape == SOAK_SHAPE_MESH) {
      b.desc.vertex_count = uint32_t(b.mesh.vertex_count());
      b.desc.triangle_count = uint32_t(b.mesh.triangle_count());
      b.desc.vertices = b.mesh.vertices.data();
      b.desc.indices = b.mesh.indices.data();
    }
    check(soak_scene_add_boundary(out.scene, &b.desc), b.label);
    append_surface(b.desc, out.shapes);
  }
  for (auto& b : blocks_) {
    b.desc.label = b.label.c_str();
    check(soak_scene_add_fluid_block(out.scene, &b.desc), b.label);
  }
  for (auto& e : emitters_) {
    e.desc.label = e.label.c_str();
    check(soak_scene_add_emitter(out.scene, &e.desc), e.label);
  }
  for (auto& c : cloths_) {
    c.desc.label = c.label.c_str();
    if (!c.mesh.indices.empty()) {
      c.desc.vertex_count = uint32_t(c.mesh.vertex_count());
      c.desc.triangle_count = uint32_t(c.mesh.triangle_count());
      c.desc.mesh_vertices = c.mesh.vertices.data();
      c.desc.mesh_indices = c.mesh.indices.data();
    }
    c.desc.pin_count = uint32_t(c.pins.size());
    c.desc.pin_indices = c.pins.empty() ? nullptr : c.pins.data();
    check(soak_scene_add_cloth(out.scene, &c.desc), c.label, c.fields);
    if (c.porous)
      check(soak_scene_set_cloth_porous(out.scene, uint32_t(&c - cloths_.data()), &c.porous_desc), c.label + ".porous",
            c.porous_fields);
    if (c.emission) {
      const std::string ep = c.label + ".porous.emission";
      check(soak_scene_set_cloth_emission(out.scene, uint32_t(&c - cloths_.data()), &c.emission_desc), ep,
            {{"cone_angle", sub(ep, "cone_angle")},
             {"max_mass_fraction", sub(ep, "max_mass_fraction")},
             {"fresh_steps", sub(ep, "fresh_steps")}});
    }
    if (c.wet) {
      const std::string wp = c.label + ".porous.wet_contact";
      check(soak_scene_set_cloth_wet_contact(out.scene, uint32_t(&c - cloths_.data()), &c.wet_desc), wp,
            {{"friction_wet", sub(wp, "friction")},
             {"saturation_half", sub(wp, "saturation_half")},
             {"adhesion_pressure", sub(wp, "adhesion_pressure")},
             {"adhesion_reach", sub(wp, "adhesion_reach")}});
    }
    if (c.darcy) {
      const std::string dp = c.label + ".porous.darcy";
      check(soak_scene_set_cloth_darcy(out.scene, uint32_t(&c - cloths_.data()), &c.darcy_desc), dp,
            {{"permeability", sub(dp, "permeability")}, {"viscosity", sub(dp, "viscosity")}});
    }
    for (const auto& m : c.pin_motion)
      check(soak_scene_add_cloth_pin_motion(out.scene, uint32_t(&c - cloths_.data()), &m.desc), m.label,
            {{"start", sub(m.label, "start")}, {"end", sub(m.label, "end")}, {"velocity", sub(m.label, "velocity")}});
    for (const auto& r : c.reservoirs)
      check(soak_scene_add_cloth_reservoir(out.scene, uint32_t(&c - cloths_.data()), &r.desc), r.label,
            {{"box_min", sub(sub(r.label, "box"), "min")},
             {"box_max", sub(sub(r.label, "box"), "max")},
             {"saturation", sub(r.label, "saturation")}});
  }
  if (contact) check(soak_scene_set_cloth_contact(out.scene, &contact_desc), "cloth_contact", {{"distance", "cloth_contact.distance"}});
  out.text = root.dump(2, ' ', false, json::error_handler_t::replace);  // overrides may hold any bytes
  return out;
}

}  // namespace

LoadedScene load_scene(soak_context* ctx, const std::string& path, const std::vector<std::string>& overrides) {
  std::ifstream in(path, std::ios::binary);
  std::error_code ec;
  if (!in || fs::is_directory(path, ec))
    throw SceneError(SOAK_ERROR_IO, path, "", path + ": cannot read the scene file (missing or not a regular file)");
  // at most kMaxSceneBytes + 1: /dev/zero or a huge file is refused, not read to the end
  std::string text;
  char chunk[1 << 16];
  while (text.size() <= kMaxSceneBytes && in.read(chunk, sizeof chunk).gcount() > 0)
    text.append(chunk, size_t(in.gcount()));
  if (text.size() > kMaxSceneBytes)
    throw SceneError(SOAK_ERROR_SCENE, path, "",
                     path + ": larger than " + std::to_string(kMaxSceneBytes >> 20) +
                         " MiB: not a scene file (meshes go in files of their own, see \"file\")");
  json root;
  Reader reader(root);
  if (!read_json(text, reader, /*comments=*/true)) {
    if (!reader.refused.empty())
      throw SceneError(SOAK_ERROR_SCENE, path, reader.at, path + ": " + (reader.at.empty() ? "" : reader.at + ": ") +
                                                            reader.refused);
    // "[json.exception.parse_error.101] parse error at line 2, column 5: syntax error ..."
    std::string what = reader.syntax;
    if (what.find("out_of_range") != std::string::npos) {  // 1e400: no position in nlohmann's message
      const size_t start = reader.position >= reader.token.size() ? reader.position - reader.token.size() : 0;
      throw SceneError(SOAK_ERROR_SCENE, path, "",
                       path + ": " + line_column(text, start) + ": the number " + clip(reader.token) +
                           " is beyond the range of a double");
    }
    const std::string at = "parse error at ";
    const size_t p = what.find(at);
    if (p != std::string::npos) what = what.substr(p + at.size());
    const size_t colon = what.find(": ");
    if (what.rfind("line ", 0) == 0 && colon != std::string::npos)
      what = what.substr(0, colon) + ": not valid JSON: " + what.substr(colon + 2);
    else
      what = "not valid JSON: " + what;
    throw SceneError(SOAK_ERROR_SCENE, path, "", path + ": " + printable(what));
  }
  Parser parser(path, ctx);
  if (!root.is_object()) parser.fail("", "expected a JSON object at the top level, found " + found(root));
  for (const std::string& o : overrides) parser.apply_override(root, o);
  return parser.build(root, path);
}

soak_solver* create_solver(soak_context* ctx, const LoadedScene& scene) {
  soak_solver* solver = nullptr;
  const soak_status s = soak_solver_create(ctx, scene.scene, &solver);
  if (s >= 0) return solver;
  std::string msg = soak_context_last_error(ctx);
  const std::string fn = "soak_solver_create: ";
  if (msg.rfind(fn, 0) == 0) msg = msg.substr(fn.size());
  // "boundaries[0]: ...", "fluid.particle_radius: ...": a key path, else none
  const size_t colon = msg.find(": ");
  std::string key = colon == std::string::npos ? "" : msg.substr(0, colon);
  if (key.find_first_not_of("abcdefghijklmnopqrstuvwxyz_.[]0123456789") != std::string::npos) key.clear();
  throw SceneError(s, scene.path, key, scene.path + ": " + msg);
}

}  // namespace soak::io
