#include "datasets/rosbag2_sqlite.h"

#include <sqlite3.h>

#include <algorithm>
#include <climits>
#include <filesystem>
#include <fstream>
#include <map>
#include <sstream>

namespace pn4d::datasets {
namespace fs = std::filesystem;
namespace {

// rosbag2's sqlite3 schema version 4 (Iron, Jazzy): rosbag2_storage_sqlite3's
// SqliteStorage::initialize.
constexpr const char* kSchemaSql[] = {
    "CREATE TABLE schema(schema_version INTEGER PRIMARY KEY, ros_distro TEXT NOT NULL);",
    "CREATE TABLE metadata(id INTEGER PRIMARY KEY, metadata_version INTEGER NOT NULL, "
    "metadata TEXT NOT NULL);",
    "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL, "
    "serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL, "
    "type_description_hash TEXT NOT NULL);",
    "CREATE TABLE message_definitions(id INTEGER PRIMARY KEY, topic_type TEXT NOT NULL, "
    "encoding TEXT NOT NULL, encoded_message_definition TEXT NOT NULL, "
    "type_description_hash TEXT NOT NULL);",
    "CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL, "
    "timestamp INTEGER NOT NULL, data BLOB NOT NULL);",
    "CREATE INDEX timestamp_idx ON messages (timestamp ASC);",
};

Status SqlError(sqlite3* db, const std::string& where, const std::string& what) {
  return Status::IoError(where + ": " + what + ": " + (db ? sqlite3_errmsg(db) : "out of memory"));
}

// A prepared statement, finalised when it goes out of scope.
class Stmt {
 public:
  Stmt(sqlite3* db, const std::string& sql) {
    rc_ = sqlite3_prepare_v2(db, sql.c_str(), -1, &s_, nullptr);
  }
  ~Stmt() { sqlite3_finalize(s_); }
  Stmt(const Stmt&) = delete;
  Stmt& operator=(const Stmt&) = delete;
  bool ok() const { return rc_ == SQLITE_OK; }
  sqlite3_stmt* get() const { return s_; }

 private:
  sqlite3_stmt* s_ = nullptr;
  int rc_ = SQLITE_OK;
};

std::string BaseName(const std::string& dir) {
  fs::path p(dir);
  while (!p.empty() && p.filename().empty()) p = p.parent_path();
  return p.filename().string();
}

// A YAML double-quoted scalar.
std::string Quote(const std::string& s) {
  std::string out = "\"";
  for (char c : s) {
    if (c == '"' || c == '\\') {
      out += '\\';
      out += c;
    } else if (c == '\n') {
      out += "\\n";
    } else {
      out += c;
    }
  }
  return out + "\"";
}

Status FindDb3(const std::string& path, std::string* db) {
  std::error_code ec;
  if (fs::is_regular_file(path, ec)) {
    *db = path;
    return Status::Ok();
  }
  if (!fs::is_directory(path, ec)) {
    return Status::NotFound(path + ": no such bag (expected a rosbag2 directory or a .db3 file)");
  }
  std::vector<std::string> found;
  for (const auto& e : fs::directory_iterator(path, ec)) {
    if (e.path().extension() == ".db3") found.push_back(e.path().string());
  }
  if (found.empty()) return Status::NotFound(path + ": bag directory holds no .db3 file");
  if (found.size() > 1) {
    return Status::Unsupported(path + ": bag is split into " + std::to_string(found.size()) +
                               " .db3 files; only single-file bags are read");
  }
  *db = found[0];
  return Status::Ok();
}

Status Pragmas(sqlite3* db, const std::string& where) {
  // WAL + synchronous=NORMAL: a committed transaction survives the process
  // being killed (it is in the WAL file, which the next open replays).
  for (const char* p : {"PRAGMA journal_mode=WAL;", "PRAGMA synchronous=NORMAL;"}) {
    if (sqlite3_exec(db, p, nullptr, nullptr, nullptr) != SQLITE_OK) {
      return SqlError(db, where, p);
    }
  }
  sqlite3_busy_timeout(db, 5000);
  return Status::Ok();
}

int ReadSchemaVersion(sqlite3* db) {
  Stmt s(db, "SELECT schema_version FROM schema ORDER BY schema_version DESC LIMIT 1;");
  if (!s.ok() || sqlite3_step(s.get()) != SQLITE_ROW) return 2;  // before the schema table
  return sqlite3_column_int(s.get(), 0);
}

Status ReadTopics(sqlite3* db, const std::string& where, std::vector<BagTopic>* topics) {
  Stmt s(db,
         "SELECT id, name, type, serialization_format, offered_qos_profiles FROM topics "
         "ORDER BY id;");
  if (!s.ok()) return SqlError(db, where, "reading the topics table");
  topics->clear();
  int rc;
  while ((rc = sqlite3_step(s.get())) == SQLITE_ROW) {
    BagTopic t;
    t.id = sqlite3_column_int64(s.get(), 0);
    auto text = [&](int col) {
      const unsigned char* p = sqlite3_column_text(s.get(), col);
      return p ? std::string(reinterpret_cast<const char*>(p)) : std::string();
    };
    t.name = text(1);
    t.type = text(2);
    t.serialization_format = text(3);
    t.offered_qos_profiles = text(4);
    topics->push_back(std::move(t));
  }
  return rc == SQLITE_DONE ? Status::Ok() : SqlError(db, where, "reading the topics table");
}

std::string WhereClause(const BagReadFilter& f) {
  std::string w = " WHERE timestamp >= ?1 AND timestamp <= ?2";
  if (!f.topic_ids.empty()) {
    w += " AND topic_id IN (";
    for (size_t i = 0; i < f.topic_ids.size(); ++i) {
      if (i > 0) w += ',';
      w += std::to_string(f.topic_ids[i]);
    }
    w += ")";
  }
  return w;
}

}  // namespace

std::string OfferedQosYaml(BagQos qos) {
  // rmw enums as numbers (metadata version 8): history 1 = keep last,
  // reliability 1 = reliable / 2 = best effort, durability 2 = volatile,
  // liveliness 1 = automatic; the default durations are "unspecified" (0).
  const bool sensor = qos == BagQos::kSensorData;
  std::ostringstream y;
  y << "- history: 1\n"
    << "  depth: " << (sensor ? 5 : 10) << "\n"
    << "  reliability: " << (sensor ? 2 : 1) << "\n"
    << "  durability: 2\n"
    << "  deadline:\n    sec: 0\n    nsec: 0\n"
    << "  lifespan:\n    sec: 0\n    nsec: 0\n"
    << "  liveliness: 1\n"
    << "  liveliness_lease_duration:\n    sec: 0\n    nsec: 0\n"
    << "  avoid_ros_namespace_conventions: false";
  return y.str();
}

// ---------------------------------------------------------------- writer --

Status Rosbag2Writer::Create(const std::string& dir, const BagWriterOptions& options,
                             std::unique_ptr<Rosbag2Writer>* out) {
  std::error_code ec;
  if (fs::exists(dir, ec) && !(fs::is_directory(dir, ec) && fs::is_empty(dir, ec))) {
    return Status::InvalidArgument(dir +
                                   ": exists and is not an empty directory (a bag is "
                                   "written into a new directory)");
  }
  fs::create_directories(dir, ec);
  if (ec) return Status::IoError(dir + ": cannot create the bag directory: " + ec.message());
  if (options.batch_messages < 1) {
    return Status::InvalidArgument("bag writer: batch_messages " +
                                   std::to_string(options.batch_messages) + " must be >= 1");
  }
  std::unique_ptr<Rosbag2Writer> w(new Rosbag2Writer());
  w->dir_ = dir;
  w->db_path_ = (fs::path(dir) / (BaseName(dir) + "_0.db3")).string();
  w->options_ = options;
  PN4D_RETURN_IF_ERROR(w->Init(/*create=*/true));
  *out = std::move(w);
  return Status::Ok();
}

Status Rosbag2Writer::OpenAppend(const std::string& dir, const BagWriterOptions& options,
                                 std::unique_ptr<Rosbag2Writer>* out) {
  std::unique_ptr<Rosbag2Writer> w(new Rosbag2Writer());
  PN4D_RETURN_IF_ERROR(FindDb3(dir, &w->db_path_));
  w->dir_ = fs::is_directory(dir) ? dir : fs::path(dir).parent_path().string();
  w->options_ = options;
  PN4D_RETURN_IF_ERROR(w->Init(/*create=*/false));
  *out = std::move(w);
  return Status::Ok();
}

Status Rosbag2Writer::Init(bool create) {
  const int flags = SQLITE_OPEN_READWRITE | (create ? SQLITE_OPEN_CREATE : 0);
  if (sqlite3_open_v2(db_path_.c_str(), &db_, flags, nullptr) != SQLITE_OK) {
    return SqlError(db_, db_path_, "cannot open the database");
  }
  PN4D_RETURN_IF_ERROR(Pragmas(db_, db_path_));
  if (create) {
    PN4D_RETURN_IF_ERROR(Exec("BEGIN;", "creating the schema"));
    for (const char* sql : kSchemaSql) PN4D_RETURN_IF_ERROR(Exec(sql, "creating the schema"));
    Stmt s(db_, "INSERT INTO schema (schema_version, ros_distro) VALUES (?, ?);");
    sqlite3_bind_int(s.get(), 1, kRosbag2SchemaVersion);
    sqlite3_bind_text(s.get(), 2, options_.ros_distro.c_str(), -1, SQLITE_TRANSIENT);
    if (!s.ok() || sqlite3_step(s.get()) != SQLITE_DONE) {
      return SqlError(db_, db_path_, "writing the schema table");
    }
    PN4D_RETURN_IF_ERROR(Exec("COMMIT;", "creating the schema"));
  } else {
    const int version = ReadSchemaVersion(db_);
    if (version < 3) {
      return Status::Unsupported(db_path_ + ": rosbag2 sqlite3 schema version " +
                                 std::to_string(version) + "; appending needs 3 or 4");
    }
  }
  if (sqlite3_prepare_v2(db_, "INSERT INTO messages (timestamp, topic_id, data) VALUES (?, ?, ?);",
                         -1, &insert_, nullptr) != SQLITE_OK) {
    return SqlError(db_, db_path_, "preparing the message insert");
  }
  return Status::Ok();
}

Rosbag2Writer::~Rosbag2Writer() {
  if (db_ != nullptr) Close();
}

Status Rosbag2Writer::Exec(const std::string& sql, const char* what) {
  if (sqlite3_exec(db_, sql.c_str(), nullptr, nullptr, nullptr) != SQLITE_OK) {
    return SqlError(db_, db_path_, what);
  }
  return Status::Ok();
}

Status Rosbag2Writer::Begin() {
  if (in_transaction_) return Status::Ok();
  PN4D_RETURN_IF_ERROR(Exec("BEGIN;", "beginning a batch"));
  in_transaction_ = true;
  return Status::Ok();
}

Status Rosbag2Writer::AddTopic(const std::string& name, const std::string& type,
                               const std::string& qos_yaml, int64_t* topic_id) {
  {
    Stmt s(db_, "SELECT id, type FROM topics WHERE name = ?;");
    sqlite3_bind_text(s.get(), 1, name.c_str(), -1, SQLITE_TRANSIENT);
    if (s.ok() && sqlite3_step(s.get()) == SQLITE_ROW) {
      const std::string have = reinterpret_cast<const char*>(sqlite3_column_text(s.get(), 1));
      if (have != type) {
        return Status::InvalidArgument(db_path_ + ": topic '" + name + "' has type '" + have +
                                       "', not '" + type + "'");
      }
      *topic_id = sqlite3_column_int64(s.get(), 0);
      return Status::Ok();
    }
  }
  Stmt s(db_,
         "INSERT INTO topics (name, type, serialization_format, offered_qos_profiles, "
         "type_description_hash) VALUES (?, ?, 'cdr', ?, '');");
  sqlite3_bind_text(s.get(), 1, name.c_str(), -1, SQLITE_TRANSIENT);
  sqlite3_bind_text(s.get(), 2, type.c_str(), -1, SQLITE_TRANSIENT);
  sqlite3_bind_text(s.get(), 3, qos_yaml.c_str(), -1, SQLITE_TRANSIENT);
  if (!s.ok() || sqlite3_step(s.get()) != SQLITE_DONE) {
    return SqlError(db_, db_path_, "adding topic '" + name + "'");
  }
  *topic_id = sqlite3_last_insert_rowid(db_);
  return Status::Ok();
}

Status Rosbag2Writer::Write(int64_t topic_id, int64_t timestamp_ns, const uint8_t* data,
                            size_t size) {
  PN4D_RETURN_IF_ERROR(Begin());
  sqlite3_bind_int64(insert_, 1, timestamp_ns);
  sqlite3_bind_int64(insert_, 2, topic_id);
  sqlite3_bind_blob64(insert_, 3, data, size, SQLITE_STATIC);
  const int rc = sqlite3_step(insert_);
  sqlite3_reset(insert_);
  sqlite3_clear_bindings(insert_);
  if (rc != SQLITE_DONE) return SqlError(db_, db_path_, "writing a message");
  if (++pending_ >= options_.batch_messages) return Commit();
  return Status::Ok();
}

Status Rosbag2Writer::Commit() {
  if (!in_transaction_) return Status::Ok();
  PN4D_RETURN_IF_ERROR(Exec("COMMIT;", "committing a batch"));
  in_transaction_ = false;
  committed_ += pending_;
  pending_ = 0;
  return Status::Ok();
}

Status Rosbag2Writer::PayloadBytes(int64_t* bytes) {
  Stmt s(db_, "SELECT COALESCE(SUM(length(data)), 0) FROM messages;");
  if (!s.ok() || sqlite3_step(s.get()) != SQLITE_ROW) {
    return SqlError(db_, db_path_, "summing message bytes");
  }
  *bytes = sqlite3_column_int64(s.get(), 0);
  return Status::Ok();
}

Status Rosbag2Writer::Prune(const BagRetention& limits, int64_t now_ns, BagPruneResult* result) {
  PN4D_RETURN_IF_ERROR(Commit());
  *result = BagPruneResult();
  // Each rule selects whole messages, oldest first; "newer" is the payload
  // of this message and every newer one (in its topic, or in the store).
  std::vector<std::string> rules;
  if (limits.max_age_ns > 0) {
    rules.push_back("SELECT id FROM messages WHERE timestamp < " +
                    std::to_string(now_ns - limits.max_age_ns));
  }
  if (limits.max_bytes_per_topic > 0) {
    rules.push_back(
        "SELECT id FROM (SELECT id, SUM(length(data)) OVER (PARTITION BY topic_id ORDER BY "
        "timestamp DESC, id DESC) AS newer FROM messages) WHERE newer > " +
        std::to_string(limits.max_bytes_per_topic));
  }
  if (limits.max_bytes_per_namespace > 0) {
    // prune_ns, filled below inside the transaction: each topic's namespace.
    rules.push_back(
        "SELECT id FROM (SELECT m.id AS id, SUM(length(m.data)) OVER (PARTITION BY n.ns ORDER "
        "BY m.timestamp DESC, m.id DESC) AS newer FROM messages m JOIN prune_ns n ON "
        "n.topic_id = m.topic_id) WHERE newer > " +
        std::to_string(limits.max_bytes_per_namespace));
  }
  if (limits.max_total_bytes > 0) {
    rules.push_back(
        "SELECT id FROM (SELECT id, SUM(length(data)) OVER (ORDER BY timestamp DESC, id DESC) "
        "AS newer FROM messages) WHERE newer > " +
        std::to_string(limits.max_total_bytes));
  }
  if (rules.empty()) return Status::Ok();
  PN4D_RETURN_IF_ERROR(Exec("BEGIN;", "pruning"));
  if (limits.max_bytes_per_namespace > 0) {
    std::vector<BagTopic> topics;
    Status st = ReadTopics(db_, db_path_, &topics);
    if (st.ok()) {
      st = Exec(
          "CREATE TEMP TABLE IF NOT EXISTS prune_ns(topic_id INTEGER PRIMARY KEY, ns TEXT NOT "
          "NULL); DELETE FROM prune_ns;",
          "pruning");
    }
    Stmt insert(db_, "INSERT INTO prune_ns(topic_id, ns) VALUES (?, ?);");
    for (size_t k = 0; st.ok() && k < topics.size(); ++k) {
      const std::string& name = topics[k].name;
      const size_t slash = name.rfind('/');
      const std::string ns = slash == std::string::npos ? std::string() : name.substr(0, slash);
      sqlite3_reset(insert.get());
      sqlite3_bind_int64(insert.get(), 1, topics[k].id);
      sqlite3_bind_text(insert.get(), 2, ns.c_str(), static_cast<int>(ns.size()), SQLITE_TRANSIENT);
      if (!insert.ok() || sqlite3_step(insert.get()) != SQLITE_DONE) {
        st = SqlError(db_, db_path_, "listing topic namespaces to prune");
      }
    }
    if (!st.ok()) {
      Exec("ROLLBACK;", "pruning");
      return st;
    }
  }
  for (const std::string& rule : rules) {
    // In sequence, so the total limit counts what the per-topic one kept.
    Stmt sum(db_, "SELECT COUNT(*), COALESCE(SUM(length(data)), 0) FROM messages WHERE id IN (" +
                      rule + ");");
    if (!sum.ok() || sqlite3_step(sum.get()) != SQLITE_ROW) {
      Exec("ROLLBACK;", "pruning");
      return SqlError(db_, db_path_, "selecting messages to prune");
    }
    result->messages_deleted += sqlite3_column_int64(sum.get(), 0);
    result->bytes_deleted += sqlite3_column_int64(sum.get(), 1);
    const Status st = Exec("DELETE FROM messages WHERE id IN (" + rule + ");", "pruning");
    if (!st.ok()) {
      Exec("ROLLBACK;", "pruning");
      return st;
    }
  }
  return Exec("COMMIT;", "pruning");
}

Status Rosbag2Writer::WriteMetadata() {
  PN4D_RETURN_IF_ERROR(Commit());
  std::vector<BagTopic> topics;
  PN4D_RETURN_IF_ERROR(ReadTopics(db_, db_path_, &topics));
  std::map<int64_t, int64_t> counts;
  int64_t total = 0, first = 0, last = 0;
  {
    Stmt s(db_,
           "SELECT topic_id, COUNT(*), MIN(timestamp), MAX(timestamp) FROM messages GROUP "
           "BY topic_id;");
    if (!s.ok()) return SqlError(db_, db_path_, "counting messages");
    bool any = false;
    while (sqlite3_step(s.get()) == SQLITE_ROW) {
      const int64_t n = sqlite3_column_int64(s.get(), 1);
      const int64_t lo = sqlite3_column_int64(s.get(), 2), hi = sqlite3_column_int64(s.get(), 3);
      counts[sqlite3_column_int64(s.get(), 0)] = n;
      total += n;
      first = any ? std::min(first, lo) : lo;
      last = any ? std::max(last, hi) : hi;
      any = true;
    }
  }
  const std::string file = fs::path(db_path_).filename().string();
  std::ostringstream y;
  y << "rosbag2_bagfile_information:\n"
    << "  version: " << kRosbag2MetadataVersion << "\n"
    << "  storage_identifier: sqlite3\n"
    << "  duration:\n    nanoseconds: " << (last - first) << "\n"
    << "  starting_time:\n    nanoseconds_since_epoch: " << first << "\n"
    << "  message_count: " << total << "\n"
    << "  topics_with_message_count:\n";
  for (const BagTopic& t : topics) {
    y << "    - topic_metadata:\n"
      << "        name: " << Quote(t.name) << "\n"
      << "        type: " << Quote(t.type) << "\n"
      << "        serialization_format: " << t.serialization_format << "\n"
      << "        offered_qos_profiles: " << Quote(t.offered_qos_profiles) << "\n"
      << "        type_description_hash: \"\"\n"
      << "      message_count: " << counts[t.id] << "\n";
  }
  if (topics.empty()) y << "    []\n";
  y << "  compression_format: \"\"\n"
    << "  compression_mode: \"\"\n"
    << "  relative_file_paths:\n    - " << file << "\n"
    << "  files:\n    - path: " << file << "\n"
    << "      starting_time:\n        nanoseconds_since_epoch: " << first << "\n"
    << "      duration:\n        nanoseconds: " << (last - first) << "\n"
    << "      message_count: " << total << "\n"
    << "  custom_data: ~\n"
    << "  ros_distro: " << options_.ros_distro << "\n";
  const std::string yaml = y.str();
  const std::string path = (fs::path(dir_) / "metadata.yaml").string();
  {
    std::ofstream f(path + ".tmp", std::ios::trunc);
    f << yaml;
    if (!f.good()) return Status::IoError(path + ": cannot write the bag's metadata");
  }
  std::error_code ec;
  fs::rename(path + ".tmp", path, ec);  // atomic: a reader sees the old or the new file
  if (ec) return Status::IoError(path + ": cannot replace the bag's metadata: " + ec.message());
  Stmt s(db_, "INSERT OR REPLACE INTO metadata (id, metadata_version, metadata) VALUES (1, ?, ?);");
  sqlite3_bind_int(s.get(), 1, kRosbag2MetadataVersion);
  sqlite3_bind_text(s.get(), 2, yaml.c_str(), -1, SQLITE_TRANSIENT);
  if (!s.ok() || sqlite3_step(s.get()) != SQLITE_DONE) {
    return SqlError(db_, db_path_, "writing the metadata table");
  }
  return Status::Ok();
}

Status Rosbag2Writer::Close() {
  if (db_ == nullptr) return Status::Ok();
  Status st = WriteMetadata();
  if (st.ok() && sqlite3_wal_checkpoint_v2(db_, nullptr, SQLITE_CHECKPOINT_TRUNCATE, nullptr,
                                           nullptr) != SQLITE_OK) {
    st = SqlError(db_, db_path_, "checkpointing the WAL");
  }
  sqlite3_finalize(insert_);
  insert_ = nullptr;
  sqlite3_close(db_);
  db_ = nullptr;
  return st;
}

// ---------------------------------------------------------------- reader --

Status Rosbag2Reader::Open(const std::string& path, std::unique_ptr<Rosbag2Reader>* out) {
  std::unique_ptr<Rosbag2Reader> r(new Rosbag2Reader());
  PN4D_RETURN_IF_ERROR(FindDb3(path, &r->db_path_));
  // Read-write when allowed, so that a WAL left by a killed writer is
  // recovered (nothing here writes); read-only for a bag we may not write.
  if (sqlite3_open_v2(r->db_path_.c_str(), &r->db_, SQLITE_OPEN_READWRITE, nullptr) != SQLITE_OK) {
    sqlite3_close(r->db_);
    r->db_ = nullptr;
    if (sqlite3_open_v2(r->db_path_.c_str(), &r->db_, SQLITE_OPEN_READONLY, nullptr) != SQLITE_OK) {
      return SqlError(r->db_, r->db_path_, "cannot open the database");
    }
  }
  sqlite3_busy_timeout(r->db_, 5000);
  {
    Stmt probe(r->db_, "SELECT id, topic_id, timestamp, data FROM messages LIMIT 0;");
    if (!probe.ok()) {
      return Status::Corrupt(r->db_path_ +
                             ": not a rosbag2 sqlite3 bag (no messages table with "
                             "id, topic_id, timestamp, data): " +
                             sqlite3_errmsg(r->db_));
    }
  }
  r->schema_version_ = ReadSchemaVersion(r->db_);
  PN4D_RETURN_IF_ERROR(ReadTopics(r->db_, r->db_path_, &r->topics_));
  *out = std::move(r);
  return Status::Ok();
}

Rosbag2Reader::~Rosbag2Reader() { sqlite3_close(db_); }

const BagTopic* Rosbag2Reader::FindTopic(const std::string& name) const {
  for (const BagTopic& t : topics_) {
    if (t.name == name) return &t;
  }
  return nullptr;
}

Status Rosbag2Reader::Read(const BagReadFilter& filter,
                           const std::function<Status(const BagMessage&)>& visit) const {
  Stmt s(db_, "SELECT id, topic_id, timestamp, data FROM messages" + WhereClause(filter) +
                  " ORDER BY timestamp, id;");
  if (!s.ok()) return SqlError(db_, db_path_, "reading messages");
  sqlite3_bind_int64(s.get(), 1, filter.from_ns);
  sqlite3_bind_int64(s.get(), 2, filter.to_ns);
  BagMessage m;
  int rc;
  while ((rc = sqlite3_step(s.get())) == SQLITE_ROW) {
    m.id = sqlite3_column_int64(s.get(), 0);
    m.topic_id = sqlite3_column_int64(s.get(), 1);
    m.timestamp_ns = sqlite3_column_int64(s.get(), 2);
    const auto* p = static_cast<const uint8_t*>(sqlite3_column_blob(s.get(), 3));
    m.data.assign(p, p + sqlite3_column_bytes(s.get(), 3));
    PN4D_RETURN_IF_ERROR(visit(m));
  }
  return rc == SQLITE_DONE ? Status::Ok() : SqlError(db_, db_path_, "reading messages");
}

Status Rosbag2Reader::Count(const BagReadFilter& filter, int64_t* messages) const {
  Stmt s(db_, "SELECT COUNT(*) FROM messages" + WhereClause(filter) + ";");
  if (!s.ok()) return SqlError(db_, db_path_, "counting messages");
  sqlite3_bind_int64(s.get(), 1, filter.from_ns);
  sqlite3_bind_int64(s.get(), 2, filter.to_ns);
  if (sqlite3_step(s.get()) != SQLITE_ROW) return SqlError(db_, db_path_, "counting messages");
  *messages = sqlite3_column_int64(s.get(), 0);
  return Status::Ok();
}

}  // namespace pn4d::datasets
