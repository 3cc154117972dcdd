#include "harness/io/minari.h"

#include <fcntl.h>
#include <hdf5.h>
#include <sys/stat.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <cmath>
#include <cstdio>
#include <cstring>
#include <mutex>

#include "harness/io/files.h"
#include "harness/io/json_io.h"

namespace maorl {
namespace {

// The Minari releases whose layouts these files follow (docs/dataset_format.md).
// Minari 0.4 reads the root attributes of main_data.hdf5 and checks their
// version as a specifier; 0.5 reads data/metadata.json and looks its version
// up in its list of supported ones (0.5.3's holds 0.4.0 to 0.5.3): 0.5.0 is
// the first release of that layout.
constexpr const char kMinariVersionSpecifier[] = "~=0.4.0";
constexpr const char kMinari05Version[] = "0.5.0";
constexpr const char kMainData[] = "data/main_data.hdf5";
constexpr const char kMetadataJson[] = "data/metadata.json";
constexpr hsize_t kCompactBytesMax = 32768;  // HDF5 allows up to 64 KiB per object header
constexpr unsigned char kHdf5Signature[8] = {0x89, 'H', 'D', 'F', '\r', '\n', 0x1a, '\n'};

// Owns one HDF5 identifier and closes it with the matching function.
class Hid {
 public:
  Hid() = default;
  Hid(hid_t id, herr_t (*close)(hid_t)) : id_(id), close_(close) {}
  ~Hid() { reset(); }
  Hid(const Hid&) = delete;
  Hid& operator=(const Hid&) = delete;
  void reset() {
    if (id_ >= 0 && close_ != nullptr) close_(id_);
    id_ = -1;
  }
  hid_t get() const { return id_; }
  bool ok() const { return id_ >= 0; }
  void adopt(hid_t id, herr_t (*close)(hid_t)) {
    reset();
    id_ = id;
    close_ = close;
  }
  hid_t release() {
    const hid_t id = id_;
    id_ = -1;
    return id;
  }

 private:
  hid_t id_ = -1;
  herr_t (*close_)(hid_t) = nullptr;
};

// The library prints its error stack to stderr by default; every failure is
// reported here as one maorl line instead.
void silence_hdf5() { H5Eset_auto2(H5E_DEFAULT, nullptr, nullptr); }

bool is_grid_pose(const float* s) {
  for (int k = 0; k < kStateDim; ++k) {
    if (!std::isfinite(s[k]) || s[k] != std::nearbyint(s[k])) return false;
  }
  return s[0] >= -10 && s[0] <= 10 && s[1] >= -10 && s[1] <= 10 && s[2] >= -1 && s[2] <= 2;
}

// ---- writing ---------------------------------------------------------------

hid_t bool_type() {
  // h5py stores numpy bool as an 8-bit enum FALSE = 0, TRUE = 1, and reads
  // exactly that type back as bool; Minari's terminations/truncations are bool.
  const hid_t type = H5Tenum_create(H5T_NATIVE_INT8);
  if (type < 0) return type;
  int8_t value = 0;
  H5Tenum_insert(type, "FALSE", &value);
  value = 1;
  H5Tenum_insert(type, "TRUE", &value);
  return type;
}

Status write_string_attribute(hid_t object, const char* name, const std::string& value, const char* file) {
  Hid type(H5Tcopy(H5T_C_S1), H5Tclose);
  if (!type.ok() || H5Tset_size(type.get(), H5T_VARIABLE) < 0 || H5Tset_cset(type.get(), H5T_CSET_UTF8) < 0) {
    return Status::error("'%s': cannot make the string type of attribute %s", file, name);
  }
  Hid space(H5Screate(H5S_SCALAR), H5Sclose);
  Hid attribute(H5Acreate2(object, name, type.get(), space.get(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  const char* text = value.c_str();
  if (!attribute.ok() || H5Awrite(attribute.get(), type.get(), &text) < 0) {
    return Status::error("'%s': cannot write attribute %s", file, name);
  }
  return Status::ok();
}

Status write_scalar_attribute(hid_t object, const char* name, hid_t file_type, hid_t memory_type, const void* value,
                              const char* file) {
  Hid space(H5Screate(H5S_SCALAR), H5Sclose);
  Hid attribute(H5Acreate2(object, name, file_type, space.get(), H5P_DEFAULT, H5P_DEFAULT), H5Aclose);
  if (!attribute.ok() || H5Awrite(attribute.get(), memory_type, value) < 0) {
    return Status::error("'%s': cannot write attribute %s", file, name);
  }
  return Status::ok();
}

Status write_int64_attribute(hid_t object, const char* name, int64_t value, const char* file) {
  return write_scalar_attribute(object, name, H5T_STD_I64LE, H5T_NATIVE_INT64, &value, file);
}

// Object creation properties without modification times: the library
// records the clock in every object header by default, which would make two
// exports of the same data differ in bytes.
hid_t untimed_properties(hid_t property_class) {
  const hid_t list = H5Pcreate(property_class);
  if (list >= 0) H5Pset_obj_track_times(list, false);
  return list;
}

Status write_dataset(hid_t group, const char* group_name, const char* name, hid_t file_type, hid_t memory_type,
                     int rank, hsize_t rows, hsize_t columns, const void* data, const char* file) {
  const hsize_t dims[2] = {rows, columns};
  Hid space(H5Screate_simple(rank, dims, nullptr), H5Sclose);
  Hid properties(untimed_properties(H5P_DATASET_CREATE), H5Pclose);
  // Small fields live in the object header (compact storage): one read per
  // field instead of two, and a third of the file size for the exhaustive
  // export's 11,854 one-step episodes.
  const hsize_t bytes = rows * (columns > 0 ? columns : 1) * H5Tget_size(file_type);
  if (properties.ok() && bytes <= kCompactBytesMax) H5Pset_layout(properties.get(), H5D_COMPACT);
  Hid dataset(H5Dcreate2(group, name, file_type, space.get(), H5P_DEFAULT, properties.get(), H5P_DEFAULT), H5Dclose);
  if (!dataset.ok()) return Status::error("'%s': cannot create %s/%s", file, group_name, name);
  if (rows > 0 && H5Dwrite(dataset.get(), memory_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, data) < 0) {
    return Status::error("'%s': cannot write %s/%s", file, group_name, name);
  }
  return Status::ok();
}

std::string space_box_json() {
  Json box;
  box["type"] = "Box";
  box["dtype"] = "float32";
  box["shape"] = Json::array({kStateDim});
  box["low"] = Json::array({-10.0, -10.0, -1.0});
  box["high"] = Json::array({10.0, 10.0, 2.0});
  return json_line(box);
}

std::string space_discrete_json() {
  Json discrete;
  discrete["type"] = "Discrete";
  discrete["dtype"] = "int64";
  discrete["start"] = 0;
  discrete["n"] = kNumActions;
  return json_line(discrete);
}

// A Gymnasium 1.x EnvSpec as JSON (what Minari parses with EnvSpec.from_json):
// the maorl.gym environment (harness/python/maorl/gym.py), so Minari's
// recover_environment() builds it wherever the maorl package is importable.
// The env truncates episodes itself (max_steps), so the spec adds no TimeLimit.
// Only fields that Gymnasium 0.29 (Minari 0.4) also knows are written.
std::string env_spec_json(const MinariMetadata& m) {
  Json spec;
  spec["id"] = m.layout == "v1" ? "maorl/GridWorld-v1" : "maorl/GridWorld-v0";
  spec["entry_point"] = "maorl.gym:GridWorldEnv";
  spec["reward_threshold"] = nullptr;
  spec["nondeterministic"] = false;
  spec["max_episode_steps"] = nullptr;
  spec["order_enforce"] = true;
  spec["disable_env_checker"] = false;
  Json kwargs;
  kwargs["layout"] = m.layout;
  kwargs["max_steps"] = m.max_episode_steps;
  spec["kwargs"] = kwargs;
  spec["additional_wrappers"] = Json::array();
  spec["vector_entry_point"] = nullptr;
  return json_line(spec);
}

// data/metadata.json, where Minari 0.5 keeps what 0.4 kept as root attributes.
// Minari turns author lists into sets, so they are lists here, not strings.
std::string metadata_json(const EpisodeStore& store, const MinariMetadata& m) {
  Json meta;
  meta["dataset_id"] = m.dataset_id;
  meta["total_episodes"] = store.episodes();
  meta["total_steps"] = store.steps();
  meta["data_format"] = "hdf5";
  meta["observation_space"] = space_box_json();
  meta["action_space"] = space_discrete_json();
  meta["env_spec"] = env_spec_json(m);
  meta["minari_version"] = kMinari05Version;
  meta["algorithm_name"] = m.algorithm_name;
  meta["author"] = Json::array({"maorl"});
  meta["maorl_layout"] = m.layout;
  meta["maorl_step_actions"] = m.step_actions;
  meta["maorl_gamma"] = m.gamma;
  return json_text(meta);
}

Status write_main_data(const char* path, const EpisodeStore& store, const MinariMetadata& m) {
  Hid file_properties(untimed_properties(H5P_FILE_CREATE), H5Pclose);
  // The 1.8 object format: a group's links live in its object header (or a
  // fractal heap when there are many) instead of a symbol table with a local
  // heap per group, which makes one-step episodes about ten times smaller.
  // h5py and every HDF5 release since 1.8 (2008) read it.
  Hid access(H5Pcreate(H5P_FILE_ACCESS), H5Pclose);
  if (access.ok()) H5Pset_libver_bounds(access.get(), H5F_LIBVER_V18, H5F_LIBVER_V18);
  Hid file(H5Fcreate(path, H5F_ACC_TRUNC, file_properties.get(), access.get()), H5Fclose);
  if (!file.ok()) return Status::error("cannot create '%s'", path);
  const hid_t root = file.get();
  MAORL_TRY(write_string_attribute(root, "dataset_id", m.dataset_id, path));
  MAORL_TRY(write_int64_attribute(root, "total_episodes", store.episodes(), path));
  MAORL_TRY(write_int64_attribute(root, "total_steps", store.steps(), path));
  MAORL_TRY(write_string_attribute(root, "env_spec", env_spec_json(m), path));
  MAORL_TRY(write_string_attribute(root, "observation_space", space_box_json(), path));
  MAORL_TRY(write_string_attribute(root, "action_space", space_discrete_json(), path));
  MAORL_TRY(write_string_attribute(root, "minari_version", kMinariVersionSpecifier, path));
  MAORL_TRY(write_string_attribute(root, "algorithm_name", m.algorithm_name, path));
  MAORL_TRY(write_string_attribute(root, "author", "maorl", path));
  MAORL_TRY(write_string_attribute(root, "author_email", "", path));
  MAORL_TRY(write_string_attribute(root, "code_permalink", "", path));
  MAORL_TRY(write_string_attribute(root, "maorl_layout", m.layout, path));
  MAORL_TRY(write_int64_attribute(root, "maorl_step_actions", m.step_actions, path));
  MAORL_TRY(write_scalar_attribute(root, "maorl_gamma", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, &m.gamma, path));

  Hid boolean(bool_type(), H5Tclose);
  Hid group_properties(untimed_properties(H5P_GROUP_CREATE), H5Pclose);
  const EpisodeView v = store.view();
  for (int64_t e = 0; e < v.episodes; ++e) {
    char name[48];
    std::snprintf(name, sizeof(name), "episode_%lld", (long long)e);
    Hid group(H5Gcreate2(root, name, H5P_DEFAULT, group_properties.get(), H5P_DEFAULT), H5Gclose);
    if (!group.ok()) return Status::error("'%s': cannot create group %s", path, name);
    const int64_t begin = v.offset[e];
    const hsize_t steps = (hsize_t)(v.offset[e + 1] - begin);
    MAORL_TRY(write_int64_attribute(group.get(), "id", e, path));
    MAORL_TRY(write_int64_attribute(group.get(), "total_steps", (int64_t)steps, path));
    MAORL_TRY(write_dataset(group.get(), name, "observations", H5T_IEEE_F32LE, H5T_NATIVE_FLOAT, 2, steps + 1, kStateDim,
                            v.observations + kStateDim * (begin + e), path));
    MAORL_TRY(write_dataset(group.get(), name, "actions", H5T_STD_I64LE, H5T_NATIVE_INT32, 1, steps, 0, v.actions + begin, path));
    MAORL_TRY(write_dataset(group.get(), name, "rewards", H5T_IEEE_F64LE, H5T_NATIVE_DOUBLE, 1, steps, 0, v.rewards + begin, path));
    MAORL_TRY(write_dataset(group.get(), name, "terminations", boolean.get(), boolean.get(), 1, steps, 0,
                            v.terminations + begin, path));
    MAORL_TRY(write_dataset(group.get(), name, "truncations", boolean.get(), boolean.get(), 1, steps, 0,
                            v.truncations + begin, path));
  }
  if (H5Fflush(root, H5F_SCOPE_GLOBAL) < 0) return Status::error("writing '%s' failed (disk full?)", path);
  file.reset();
  // The data reaches the disk before the rename makes it the real file.
  const int fd = ::open(path, O_RDONLY | O_CLOEXEC);
  const bool synced = fd >= 0 && ::fsync(fd) == 0;
  if (fd >= 0) ::close(fd);
  if (!synced) return Status::error("writing '%s' failed: %s", path, std::strerror(errno));
  return Status::ok();
}

// ---- reading ---------------------------------------------------------------

// A scalar (one-element) integer attribute; `required` false leaves *out
// unchanged when the attribute is absent.
Status read_int_attribute(hid_t object, const char* object_name, const char* name, bool required, int64_t* out,
                          const char* file) {
  const htri_t exists = H5Aexists(object, name);
  if (exists <= 0) {
    return required ? Status::error("Minari file '%s': %s has no attribute %s", file, object_name, name) : Status::ok();
  }
  Hid attribute(H5Aopen(object, name, H5P_DEFAULT), H5Aclose);
  Hid type(attribute.ok() ? H5Aget_type(attribute.get()) : -1, H5Tclose);
  Hid space(attribute.ok() ? H5Aget_space(attribute.get()) : -1, H5Sclose);
  if (!type.ok() || !space.ok() || H5Tget_class(type.get()) != H5T_INTEGER || H5Sget_simple_extent_npoints(space.get()) != 1) {
    return Status::error("Minari file '%s': %s attribute %s is not one integer", file, object_name, name);
  }
  int64_t value = 0;
  if (H5Aread(attribute.get(), H5T_NATIVE_INT64, &value) < 0) {
    return Status::error("Minari file '%s': %s attribute %s cannot be read", file, object_name, name);
  }
  *out = value;
  return Status::ok();
}

Status read_double_attribute(hid_t object, const char* name, double* out, const char* file) {
  if (H5Aexists(object, name) <= 0) return Status::ok();
  Hid attribute(H5Aopen(object, name, H5P_DEFAULT), H5Aclose);
  Hid type(attribute.ok() ? H5Aget_type(attribute.get()) : -1, H5Tclose);
  Hid space(attribute.ok() ? H5Aget_space(attribute.get()) : -1, H5Sclose);
  double value = 0.0;
  if (!type.ok() || !space.ok() || H5Tget_class(type.get()) != H5T_FLOAT || H5Sget_simple_extent_npoints(space.get()) != 1 ||
      H5Aread(attribute.get(), H5T_NATIVE_DOUBLE, &value) < 0 || !std::isfinite(value)) {
    return Status::error("Minari file '%s': the root attribute %s is not one finite number", file, name);
  }
  *out = value;
  return Status::ok();
}

// Shape and class of one field of an episode group. A 1-D field may be
// stored as (T) or (T, 1), as Minari's documentation shows both.
struct FieldShape {
  int64_t rows = 0;
  int64_t columns = 0;  // 0 for (T)
  H5T_class_t type_class = H5T_NO_CLASS;
  size_t type_size = 0;
};

Status open_field(hid_t group, const char* group_name, const char* field, const char* file, Hid* dataset,
                  FieldShape* shape) {
  if (H5Lexists(group, field, H5P_DEFAULT) <= 0) {
    return Status::error("Minari file '%s': %s has no field %s", file, group_name, field);
  }
  Hid opened(H5Dopen2(group, field, H5P_DEFAULT), H5Dclose);
  if (!opened.ok()) return Status::error("Minari file '%s': %s/%s is not a dataset", file, group_name, field);
  Hid space(H5Dget_space(opened.get()), H5Sclose);
  Hid type(H5Dget_type(opened.get()), H5Tclose);
  const int rank = space.ok() ? H5Sget_simple_extent_ndims(space.get()) : -1;
  if (!type.ok() || rank < 1 || rank > 2) {
    return Status::error("Minari file '%s': %s/%s must have 1 or 2 dimensions", file, group_name, field);
  }
  hsize_t dims[2] = {0, 0};
  H5Sget_simple_extent_dims(space.get(), dims, nullptr);
  if (dims[0] > (hsize_t)kMinariStepsMax + 1 || dims[1] > 64) {
    return Status::error("Minari file '%s': %s/%s is larger than %lld rows", file, group_name, field,
                         (long long)kMinariStepsMax);
  }
  shape->rows = (int64_t)dims[0];
  shape->columns = rank == 2 ? (int64_t)dims[1] : 0;
  shape->type_class = H5Tget_class(type.get());
  shape->type_size = H5Tget_size(type.get());
  dataset->adopt(opened.release(), H5Dclose);
  return Status::ok();
}

Status expect_rows(const FieldShape& shape, int64_t rows, bool one_column, const char* group_name, const char* field,
                   const char* file) {
  const bool columns_ok = one_column ? (shape.columns == 0 || shape.columns == 1) : shape.columns == kStateDim;
  if (shape.rows != rows || !columns_ok) {
    return one_column ? Status::error("Minari file '%s': %s/%s has shape (%lld, %lld), expected (%lld) or (%lld, 1)", file,
                                      group_name, field, (long long)shape.rows, (long long)shape.columns, (long long)rows,
                                      (long long)rows)
                      : Status::error("Minari file '%s': %s/%s has shape (%lld, %lld), expected (%lld, %d)", file,
                                      group_name, field, (long long)shape.rows, (long long)shape.columns, (long long)rows,
                                      kStateDim);
  }
  return Status::ok();
}

Status read_values(hid_t dataset, hid_t memory_type, void* out, const char* group_name, const char* field, const char* file) {
  if (H5Dread(dataset, memory_type, H5S_ALL, H5S_ALL, H5P_DEFAULT, out) < 0) {
    return Status::error("Minari file '%s': %s/%s cannot be read (damaged, or of a type that does not convert)", file,
                         group_name, field);
  }
  return Status::ok();
}

// A bool field: h5py's 8-bit enum, or any integer type, each value 0 or 1.
Status read_flags(hid_t dataset, const FieldShape& shape, uint8_t* out, const char* group_name, const char* field,
                  const char* file) {
  const int64_t rows = shape.rows;
  if (shape.type_class == H5T_INTEGER) {
    std::vector<int64_t> values((size_t)rows);
    MAORL_TRY(read_values(dataset, H5T_NATIVE_INT64, values.data(), group_name, field, file));
    for (int64_t i = 0; i < rows; ++i) {
      if (values[i] != 0 && values[i] != 1) {
        return Status::error("Minari file '%s': %s/%s, step %lld: %lld is not a bool (0 or 1)", file, group_name, field,
                             (long long)i, (long long)values[i]);
      }
      out[i] = (uint8_t)values[i];
    }
    return Status::ok();
  }
  if (shape.type_class != H5T_ENUM || shape.type_size != 1) {
    return Status::error("Minari file '%s': %s/%s must be bool (an 8-bit enum, as h5py writes it) or integer", file,
                         group_name, field);
  }
  Hid file_type(H5Dget_type(dataset), H5Tclose);
  Hid memory(file_type.ok() ? H5Tget_native_type(file_type.get(), H5T_DIR_DEFAULT) : -1, H5Tclose);
  if (!memory.ok() || H5Tget_size(memory.get()) != 1) {
    return Status::error("Minari file '%s': %s/%s has an unusable enum type", file, group_name, field);
  }
  std::vector<int8_t> values((size_t)rows);
  MAORL_TRY(read_values(dataset, memory.get(), values.data(), group_name, field, file));
  for (int64_t i = 0; i < rows; ++i) {
    if (values[i] != 0 && values[i] != 1) {
      return Status::error("Minari file '%s': %s/%s, step %lld: enum value %d is not FALSE (0) or TRUE (1)", file,
                           group_name, field, (long long)i, (int)values[i]);
    }
    out[i] = (uint8_t)values[i];
  }
  return Status::ok();
}

// The five fields of one episode group, opened and their shapes checked
// against the episode's length (its actions).
struct EpisodeFields {
  Hid actions_set, observations_set, rewards_set, terminations_set, truncations_set;
  FieldShape actions, observations, rewards, terminations, truncations;
  int64_t steps = 0;
};

Status open_episode_fields(hid_t group, const char* name, const char* file, const EpisodeStore& store, EpisodeFields* f) {
  MAORL_TRY(open_field(group, name, "actions", file, &f->actions_set, &f->actions));
  const int64_t steps = f->actions.rows;
  if (steps < 1) return Status::error("Minari file '%s': %s/actions is empty (an episode has at least one step)", file, name);
  if (store.steps() + steps > kMinariStepsMax) {
    return Status::error("Minari file '%s': more than %lld steps in all (at %s)", file, (long long)kMinariStepsMax, name);
  }
  f->steps = steps;
  MAORL_TRY(expect_rows(f->actions, steps, true, name, "actions", file));
  if (f->actions.type_class != H5T_INTEGER) return Status::error("Minari file '%s': %s/actions must be integers (Discrete(3))", file, name);
  MAORL_TRY(open_field(group, name, "observations", file, &f->observations_set, &f->observations));
  MAORL_TRY(expect_rows(f->observations, steps + 1, false, name, "observations", file));
  if (f->observations.type_class != H5T_FLOAT && f->observations.type_class != H5T_INTEGER) {
    return Status::error("Minari file '%s': %s/observations must be numbers", file, name);
  }
  MAORL_TRY(open_field(group, name, "rewards", file, &f->rewards_set, &f->rewards));
  MAORL_TRY(expect_rows(f->rewards, steps, true, name, "rewards", file));
  if (f->rewards.type_class != H5T_FLOAT && f->rewards.type_class != H5T_INTEGER) {
    return Status::error("Minari file '%s': %s/rewards must be numbers", file, name);
  }
  MAORL_TRY(open_field(group, name, "terminations", file, &f->terminations_set, &f->terminations));
  MAORL_TRY(expect_rows(f->terminations, steps, true, name, "terminations", file));
  MAORL_TRY(open_field(group, name, "truncations", file, &f->truncations_set, &f->truncations));
  return expect_rows(f->truncations, steps, true, name, "truncations", file);
}

// steps + 1 observations, each a grid pose.
Status read_episode_observations(const EpisodeFields& f, const char* name, const char* file, float* obs) {
  MAORL_TRY(read_values(f.observations_set.get(), H5T_NATIVE_FLOAT, obs, name, "observations", file));
  for (int64_t i = 0; i <= f.steps; ++i) {
    if (!is_grid_pose(obs + kStateDim * i)) {
      return Status::error("Minari file '%s': %s/observations, row %lld: (%g, %g, %g) is not a grid pose (x - 10 and y - 10 integers in -10..10, dir - 1 in -1..2)",
                           file, name, (long long)i, (double)obs[kStateDim * i], (double)obs[kStateDim * i + 1],
                           (double)obs[kStateDim * i + 2]);
    }
  }
  return Status::ok();
}

// steps actions, each 0, 1 or 2 (Discrete(3)).
Status read_episode_actions(const EpisodeFields& f, const char* name, const char* file, int32_t* actions) {
  std::vector<int64_t> action_values((size_t)f.steps);
  MAORL_TRY(read_values(f.actions_set.get(), H5T_NATIVE_INT64, action_values.data(), name, "actions", file));
  for (int64_t i = 0; i < f.steps; ++i) {
    if (action_values[i] < 0 || action_values[i] >= kNumActions) {
      return Status::error("Minari file '%s': %s/actions, step %lld: %lld is not 0, 1 or 2", file, name, (long long)i,
                           (long long)action_values[i]);
    }
    actions[i] = (int32_t)action_values[i];
  }
  return Status::ok();
}

// steps rewards, each a finite float.
Status read_episode_rewards(const EpisodeFields& f, const char* name, const char* file, double* reward) {
  MAORL_TRY(read_values(f.rewards_set.get(), H5T_NATIVE_DOUBLE, reward, name, "rewards", file));
  for (int64_t i = 0; i < f.steps; ++i) {
    if (!std::isfinite(reward[i]) || std::fabs(reward[i]) > 1e30) {
      return Status::error("Minari file '%s': %s/rewards, step %lld: %g is not a finite float", file, name, (long long)i, reward[i]);
    }
  }
  return Status::ok();
}

// The termination and truncation flags: an episode may end only at its last step.
Status read_episode_ends(const EpisodeFields& f, const char* name, const char* file, uint8_t* terminated, uint8_t* truncated) {
  MAORL_TRY(read_flags(f.terminations_set.get(), f.terminations, terminated, name, "terminations", file));
  MAORL_TRY(read_flags(f.truncations_set.get(), f.truncations, truncated, name, "truncations", file));
  for (int64_t i = 0; i + 1 < f.steps; ++i) {
    if (terminated[i] != 0 || truncated[i] != 0) {
      return Status::error("Minari file '%s': %s/%s, step %lld of %lld: the episode ends there but goes on", file, name,
                           terminated[i] != 0 ? "terminations" : "truncations", (long long)i, (long long)f.steps);
    }
  }
  return Status::ok();
}

Status read_episode(hid_t root, int64_t e, const char* file, EpisodeStore* store) {
  char name[48];
  std::snprintf(name, sizeof(name), "episode_%lld", (long long)e);
  if (H5Lexists(root, name, H5P_DEFAULT) <= 0) {
    return Status::error("Minari file '%s': group %s is missing (total_episodes, or the root's link count, says there are more)",
                         file, name);
  }
  Hid group(H5Gopen2(root, name, H5P_DEFAULT), H5Gclose);
  if (!group.ok()) return Status::error("Minari file '%s': %s is not a group", file, name);
  EpisodeFields fields;
  MAORL_TRY(open_episode_fields(group.get(), name, file, *store, &fields));
  const int64_t steps = fields.steps;
  const size_t first_step = (size_t)store->steps();
  const size_t first_observation = store->observations.size();
  store->observations.resize(first_observation + (size_t)(steps + 1) * kStateDim);
  store->actions.resize(first_step + (size_t)steps);
  store->rewards.resize(first_step + (size_t)steps);
  store->terminations.resize(first_step + (size_t)steps);
  store->truncations.resize(first_step + (size_t)steps);
  MAORL_TRY(read_episode_observations(fields, name, file, store->observations.data() + first_observation));
  MAORL_TRY(read_episode_actions(fields, name, file, store->actions.data() + first_step));
  MAORL_TRY(read_episode_rewards(fields, name, file, store->rewards.data() + first_step));
  MAORL_TRY(read_episode_ends(fields, name, file, store->terminations.data() + first_step,
                              store->truncations.data() + first_step));
  store->offset.push_back(store->steps() + steps);
  return Status::ok();
}

std::string main_data_path(const char* path) {
  struct stat info;
  if (::stat(path, &info) == 0 && S_ISDIR(info.st_mode)) return std::string(path) + "/" + kMainData;
  return path;
}

}  // namespace

EpisodeView EpisodeStore::view() const {
  EpisodeView v;
  v.episodes = episodes();
  v.offset = offset.data();
  v.observations = observations.data();
  v.actions = actions.data();
  v.rewards = rewards.data();
  v.terminations = terminations.data();
  v.truncations = truncations.data();
  return v;
}

void episodes_from_rows(const Dataset& d, EpisodeStore* out) {
  *out = EpisodeStore();
  out->observations.reserve((size_t)d.count * 2 * kStateDim);
  for (int64_t i = 0; i < d.count; ++i) {
    out->observations.insert(out->observations.end(), d.state + kStateDim * i, d.state + kStateDim * (i + 1));
    out->observations.insert(out->observations.end(), d.next_state + kStateDim * i, d.next_state + kStateDim * (i + 1));
    out->actions.push_back(d.action[i]);
    out->rewards.push_back((double)d.reward[i]);  // a float widens exactly
    out->terminations.push_back(d.done[i] != 0);
    out->truncations.push_back(d.done[i] == 0);
    out->offset.push_back(i + 1);
  }
}

Status minari_write(const char* out_dir, const EpisodeStore& episodes, const MinariMetadata& metadata) {
  silence_hdf5();
  const std::string dir = std::string(out_dir) + "/data";
  MAORL_TRY(make_dirs(dir));
  const std::string final_path = std::string(out_dir) + "/" + kMainData;
  const std::string temporary = final_path + ".tmp";
  // The metadata first, so a main_data.hdf5 that Minari 0.5 can find always
  // has its metadata.json beside it (both are written through temporary files).
  MAORL_TRY(write_file_atomic(std::string(out_dir) + "/" + kMetadataJson, metadata_json(episodes, metadata)));
  const Status written = write_main_data(temporary.c_str(), episodes, metadata);
  if (!written.is_ok()) {
    std::remove(temporary.c_str());
    Status failed = written;
    failed.with_context("'%s' was left unchanged", final_path.c_str());
    return failed;
  }
  if (std::rename(temporary.c_str(), final_path.c_str()) != 0) {
    const int error_number = errno;
    std::remove(temporary.c_str());
    return Status::error("cannot rename '%s' to '%s': %s", temporary.c_str(), final_path.c_str(), std::strerror(error_number));
  }
  return Status::ok();
}

namespace {

// The last file read, by path and identity (device, inode, size, change
// time): a run reads its dataset file three times while it plans and
// starts (to count rows, to size the aligner, to load it), and HDF5 takes
// about 0.2 ms per episode group. Only successfully read files are kept.
struct ReadCache {
  std::mutex mutex;
  std::string path;
  struct stat identity {};
  EpisodeStore episodes;
  MinariMetadata metadata;
  bool valid = false;
};
ReadCache& read_cache() {
  static ReadCache cache;
  return cache;
}
bool same_identity(const struct stat& a, const struct stat& b) {
  return a.st_dev == b.st_dev && a.st_ino == b.st_ino && a.st_size == b.st_size && a.st_mtim.tv_sec == b.st_mtim.tv_sec &&
         a.st_mtim.tv_nsec == b.st_mtim.tv_nsec && a.st_ctim.tv_sec == b.st_ctim.tv_sec && a.st_ctim.tv_nsec == b.st_ctim.tv_nsec;
}

Status minari_read_uncached(const std::string& file_path, EpisodeStore* out, MinariMetadata* metadata);

}  // namespace

Status minari_read(const char* path, EpisodeStore* out, MinariMetadata* metadata) {
  const std::string file_path = main_data_path(path);
  struct stat identity {};
  const bool known = ::stat(file_path.c_str(), &identity) == 0 && S_ISREG(identity.st_mode);
  ReadCache& cache = read_cache();
  std::lock_guard<std::mutex> lock(cache.mutex);
  if (known && cache.valid && cache.path == file_path && same_identity(cache.identity, identity)) {
    *out = cache.episodes;
    *metadata = cache.metadata;
    return Status::ok();
  }
  MAORL_TRY(minari_read_uncached(file_path, out, metadata));
  if (known) {
    cache.path = file_path;
    cache.identity = identity;
    cache.episodes = *out;
    cache.metadata = *metadata;
    cache.valid = true;
  }
  return Status::ok();
}

namespace {

Status minari_read_uncached(const std::string& file_path, EpisodeStore* out, MinariMetadata* metadata) {
  silence_hdf5();
  const char* file = file_path.c_str();
  *out = EpisodeStore();
  *metadata = MinariMetadata();
  if (H5Fis_hdf5(file) <= 0) return Status::error("Minari file '%s': not an HDF5 file (or it cannot be opened)", file);
  Hid handle(H5Fopen(file, H5F_ACC_RDONLY, H5P_DEFAULT), H5Fclose);
  if (!handle.ok()) return Status::error("Minari file '%s': cannot open it as HDF5 (damaged?)", file);
  const hid_t root = handle.get();
  int64_t total_episodes = 0;
  int64_t total_steps = 0;
  // Minari 0.4 files (and ours) carry the counts as root attributes; Minari
  // 0.5 writes them to metadata.json only, and its files have no root
  // attributes at all. Then the episodes are the root's links, which must be
  // episode_0 .. episode_<n-1> (a missing one is refused below), and the
  // step count is theirs.
  const bool counted = H5Aexists(root, "total_episodes") > 0 || H5Aexists(root, "total_steps") > 0;
  if (counted) {
    MAORL_TRY(read_int_attribute(root, "the root group", "total_episodes", true, &total_episodes, file));
    MAORL_TRY(read_int_attribute(root, "the root group", "total_steps", true, &total_steps, file));
  } else {
    H5G_info_t links;
    if (H5Gget_info(root, &links) < 0) return Status::error("Minari file '%s': cannot list the root group", file);
    total_episodes = (int64_t)std::min<hsize_t>(links.nlinks, (hsize_t)kMinariStepsMax + 1);
  }
  if (total_episodes < 0 || total_episodes > kMinariStepsMax || total_steps < 0 || total_steps > kMinariStepsMax) {
    return Status::error("Minari file '%s': total_episodes %lld / total_steps %lld outside 0..%lld", file,
                         (long long)total_episodes, (long long)total_steps, (long long)kMinariStepsMax);
  }
  // The string attributes (dataset_id, algorithm_name, maorl_layout, the
  // spaces) are not read: nothing the rows depend on is in them, and
  // libhdf5 1.10.8 reads a damaged variable-length string out of bounds
  // (H5HG_read, found by fuzz_minari; tests/corpus/fuzz_minari/regress_*).
  // The fields' type checks keep every other variable-length read away too.
  MAORL_TRY(read_int_attribute(root, "the root group", "maorl_step_actions", false, &metadata->step_actions, file));
  if (metadata->step_actions < 1 || metadata->step_actions > kDatasetStepsMax) {
    return Status::error("Minari file '%s': the root attribute maorl_step_actions is %lld, expected 1..%d", file,
                         (long long)metadata->step_actions, kDatasetStepsMax);
  }
  MAORL_TRY(read_double_attribute(root, "maorl_gamma", &metadata->gamma, file));
  out->offset.reserve((size_t)total_episodes + 1);
  for (int64_t e = 0; e < total_episodes; ++e) MAORL_TRY(read_episode(root, e, file, out));
  if (!counted) total_steps = out->steps();
  if (out->steps() != total_steps) {
    return Status::error("Minari file '%s': the root attribute total_steps is %lld, but the episodes hold %lld steps", file,
                         (long long)total_steps, (long long)out->steps());
  }
  return Status::ok();
}

}  // namespace

bool dataset_file_is_minari(const char* path) {
  struct stat info;
  if (::stat(path, &info) == 0 && S_ISDIR(info.st_mode)) return true;
  std::FILE* file = std::fopen(path, "rb");
  if (file == nullptr) return false;
  unsigned char head[8] = {0};
  const size_t got = std::fread(head, 1, sizeof(head), file);
  std::fclose(file);
  return got == sizeof(head) && std::memcmp(head, kHdf5Signature, sizeof(head)) == 0;
}

namespace {

// rows_steps of a Minari file for an n_step learner (minari.h).
Status minari_rows_steps(const char* path, const MinariMetadata& m, int32_t n_step, int32_t* rows_steps) {
  if (m.step_actions == n_step) {
    *rows_steps = 1;
  } else if (m.step_actions == 1) {
    *rows_steps = n_step;
  } else {
    return Status::error("Minari file '%s': each stored step spans %lld actions (maorl_step_actions), which an n_step = %d learner cannot split or join; read it with n_step = %lld",
                         path, (long long)m.step_actions, n_step, (long long)m.step_actions);
  }
  return Status::ok();
}

// A learner bootstraps a non-terminal row with gamma^n_step, so every such
// row must span n_step actions (docs/dataset_format.md "What the importer infers").
Status check_row_steps(const char* path, const Dataset& d, int32_t n_step) {
  for (int64_t i = 0; i < d.count; ++i) {
    if (!d.done[i] && d.steps[i] != n_step) {
      return Status::error("dataset '%s' holds %d-action rows (inferred from its pose changes), but dataset.n_step is %d",
                           path, d.steps[i], n_step);
    }
  }
  return Status::ok();
}

}  // namespace

Status dataset_file_count_rows(const char* path, int32_t n_step, int64_t* rows) {
  if (!dataset_file_is_minari(path)) return count_dataset_csv_rows(path, rows);
  EpisodeStore store;
  MinariMetadata metadata;
  MAORL_TRY(minari_read(path, &store, &metadata));
  int32_t rows_steps = 1;
  MAORL_TRY(minari_rows_steps(path, metadata, n_step, &rows_steps));
  *rows = dataset_rows_from_episodes_count(store.view(), rows_steps);
  return Status::ok();
}

Status dataset_file_read(const char* path, int32_t n_step, double gamma, Arena& arena, Dataset* out) {
  if (!dataset_file_is_minari(path)) {
    MAORL_TRY(read_dataset_csv(path, arena, out));
    return check_row_steps(path, *out, n_step);
  }
  EpisodeStore store;
  MinariMetadata metadata;
  MAORL_TRY(minari_read(path, &store, &metadata));
  int32_t rows_steps = 1;
  MAORL_TRY(minari_rows_steps(path, metadata, n_step, &rows_steps));
  char source[1100];
  std::snprintf(source, sizeof(source), "Minari file '%s'", path);
  MAORL_TRY(dataset_from_episodes(store.view(), rows_steps, gamma, source, arena, out));
  return check_row_steps(path, *out, n_step);
}

namespace {

// A learned model needs T(s, a) one action at a time; a row or stored step of
// k > 1 actions records neither the states in between nor the later actions.
Status refuse_multi_action(const char* path, bool minari, int64_t actions) {
  if (minari) {
    return Status::error("Minari file '%s': each stored step spans %lld actions (maorl_step_actions), but the learned model "
                         "needs one-step transitions; give a file of episodes (maorl dataset collect --format minari)",
                         path, (long long)actions);
  }
  return Status::error("dataset '%s' holds %lld-action rows, but the learned model needs one-step transitions, which "
                       "n-step rows do not record; give the Minari file of the episodes, or a one-step CSV (maorl "
                       "dataset collect --n-step 1) with dataset.n_step = 1",
                       path, (long long)actions);
}

// Every row of a one-step CSV spans one action: the importer's inferred count
// (docs/dataset_format.md "What the importer infers") is 1 for all of them.
Status check_one_step_rows(const char* path, const Dataset& d) {
  for (int64_t i = 0; i < d.count; ++i) {
    if (d.steps[i] != 1) return refuse_multi_action(path, false, d.steps[i]);
  }
  return Status::ok();
}

Status read_one_step_minari(const char* path, EpisodeStore* store) {
  MinariMetadata metadata;
  MAORL_TRY(minari_read(path, store, &metadata));
  if (metadata.step_actions != 1) return refuse_multi_action(path, true, metadata.step_actions);
  return Status::ok();
}

}  // namespace

Status dataset_file_count_one_step(const char* path, int64_t* rows) {
  if (dataset_file_is_minari(path)) {
    EpisodeStore store;
    MAORL_TRY(read_one_step_minari(path, &store));
    *rows = dataset_rows_from_episodes_count(store.view(), 1);
    return Status::ok();
  }
  // The CSV is read in full so that a multi-action file is refused by the
  // plan already (maorl plan), not only when the run starts.
  int64_t count = 0;
  MAORL_TRY(count_dataset_csv_rows(path, &count));
  Arena temp;
  MAORL_TRY(temp.init("one-step rows", dataset_plan_bytes_for_rows(count)));
  Dataset d;
  MAORL_TRY(read_dataset_csv(path, temp, &d));
  MAORL_TRY(check_one_step_rows(path, d));
  *rows = d.count;
  return Status::ok();
}

Status dataset_file_read_one_step(const char* path, Arena& arena, Dataset* out) {
  if (!dataset_file_is_minari(path)) {
    MAORL_TRY(read_dataset_csv(path, arena, out));
    return check_one_step_rows(path, *out);
  }
  EpisodeStore store;
  MAORL_TRY(read_one_step_minari(path, &store));
  char source[1100];
  std::snprintf(source, sizeof(source), "Minari file '%s'", path);
  // One stored step per row: the reward is the step's own, so gamma is unused.
  return dataset_from_episodes(store.view(), 1, 1.0, source, arena, out);
}

}  // namespace maorl
