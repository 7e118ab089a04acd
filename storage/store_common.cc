#include "storage/store_common.h"

#include <algorithm>

#include "core/replay.h"
#include "core/sha256.h"

namespace robotteam::storage::internal {

namespace {
constexpr int kDefaultPageSize = 50;
constexpr int kMaxPageSize = 1000;
}  // namespace

const std::string& OrDefault(const std::string& workspace_id) {
  static const std::string kDefault = "default";
  return workspace_id.empty() ? kDefault : workspace_id;
}

std::string Quoted(std::string_view s) {
  std::string out = "\"";
  out += s;
  out += '"';
  return out;
}

Status WorkspaceNotFound(const std::string& id) {
  return Status::NotFound("workspace " + Quoted(id) + " not found");
}
Status StructureNotFound(int64_t id) {
  return Status::NotFound("structure " + std::to_string(id) + " not found");
}
Status DemonstrationNotFound(int64_t id) {
  return Status::NotFound("demonstration " + std::to_string(id) + " not found");
}
Status ModelNotFound(int64_t version) {
  return Status::NotFound("model version " + std::to_string(version) + " not found");
}

int ClampPageSize(int page_size) {
  if (page_size <= 0) return kDefaultPageSize;
  return std::min(page_size, kMaxPageSize);
}

// ---- Encodings ----

std::string EncodeBlockTypes(const std::vector<BlockType>& types) {
  std::string out;
  for (size_t i = 0; i < types.size(); ++i) {
    if (i > 0) out += ',';
    out += types[i].name;
    out += ':';
    out += types[i].symbol;
  }
  return out;
}

// Names never contain ':' or ','; a symbol is exactly one character (which may be ',' or ':').
StatusOr<std::vector<BlockType>> DecodeBlockTypes(std::string_view text) {
  std::vector<BlockType> types;
  size_t i = 0;
  while (i < text.size()) {
    const size_t colon = text.find(':', i);
    if (colon == std::string_view::npos || colon + 1 >= text.size()) {
      return Status::DataLoss("block types \"" + std::string(text) + "\": expected NAME:symbol");
    }
    types.push_back(BlockType{std::string(text.substr(i, colon - i)), text[colon + 1]});
    i = colon + 2;
    if (i < text.size()) {
      if (text[i] != ',') {
        return Status::DataLoss("block types \"" + std::string(text) + "\": expected ','");
      }
      ++i;
    }
  }
  return types;
}

std::string EncodeActions(const WorkspaceSpec& spec, const std::vector<Action>& actions) {
  std::string out(actions.size() * 2, '\0');
  for (size_t i = 0; i < actions.size(); ++i) {
    const auto id = static_cast<unsigned>(spec.ActionId(actions[i]));
    out[2 * i] = static_cast<char>(id & 0xFF);
    out[2 * i + 1] = static_cast<char>((id >> 8) & 0xFF);
  }
  return out;
}

Status DecodeActionIds(std::string_view blob, int action_count, std::vector<int>* ids) {
  ids->clear();
  if (blob.size() % 2 != 0) return Status::DataLoss("actions: odd blob length");
  ids->reserve(blob.size() / 2);
  for (size_t i = 0; i < blob.size(); i += 2) {
    const int id =
        static_cast<unsigned char>(blob[i]) | (static_cast<unsigned char>(blob[i + 1]) << 8);
    if (id >= action_count) {
      return Status::DataLoss("actions: step " + std::to_string(i / 2 + 1) + ": action id " +
                              std::to_string(id) + " outside 0.." +
                              std::to_string(action_count - 1));
    }
    ids->push_back(id);
  }
  return Status::Ok();
}

// ---- Checks ----

Status CheckWorkspaceId(const std::string& id) {
  const bool ok = !id.empty() && id.size() <= 40 && std::all_of(id.begin(), id.end(), [](char c) {
    return (c >= 'a' && c <= 'z') || (c >= '0' && c <= '9') || c == '-';
  });
  if (ok) return Status::Ok();
  return Status::InvalidArgument("workspace id " + Quoted(id) + ": must match [a-z0-9-]{1,40}");
}

Status CheckSpec(const WorkspaceRecord& workspace, const WorkspaceSpec& spec) {
  if (spec == workspace.spec) return Status::Ok();
  return Status::InvalidArgument("wrong workspace: the structure is in a " + spec.ToString() +
                                 " workspace, " + Quoted(workspace.id) + " is " +
                                 workspace.spec.ToString());
}

Status CheckSubmission(const WorkspaceRecord& workspace, const Demonstration& demo,
                       const std::string& client_request_id) {
  if (client_request_id.size() > kMaxClientRequestIdChars) {
    return Status::InvalidArgument(
        "client_request_id: " + std::to_string(client_request_id.size()) + " characters, at most " +
        std::to_string(kMaxClientRequestIdChars));
  }
  RT_RETURN_IF_ERROR(CheckSpec(workspace, demo.structure.spec()));
  if (demo.demonstrator.empty()) {
    return Status::InvalidArgument("demonstrator: must not be empty");
  }
  switch (demo.source) {
    case DemoSource::kArTablet:
    case DemoSource::kSimulator:
    case DemoSource::kSynthetic:
      break;
    default:
      return Status::InvalidArgument("source: must be AR_TABLET, SIMULATOR or SYNTHETIC, got " +
                                     std::string(DemoSourceName(demo.source)));
  }
  return ValidateDemonstration(demo);
}

StatusOr<std::string> CheckArtifact(const ModelRecord& meta, const std::string& artifact) {
  std::string sha = Sha256Hex(artifact);
  if (meta.artifact_sha256 != sha) {
    return Status::InvalidArgument("artifact checksum mismatch: the record says " +
                                   Quoted(meta.artifact_sha256) + ", the artifact's SHA-256 is " +
                                   sha);
  }
  const auto size = static_cast<int64_t>(artifact.size());
  if (meta.artifact_size != 0 && meta.artifact_size != size) {
    return Status::InvalidArgument("artifact size mismatch: the record says " +
                                   std::to_string(meta.artifact_size) + ", the artifact has " +
                                   std::to_string(size) + " bytes");
  }
  return sha;
}

// ---- Filters ----

StatusOr<Sql> DemoWhere(const DemoFilter& f) {
  const size_t values = f.structure_ids.size() + f.exclude_structure_ids.size() +
                        f.demonstrators.size() + f.sources.size();
  if (values > kMaxFilterValues) {
    return Status::InvalidArgument("filter: " + std::to_string(values) + " values, at most " +
                                   std::to_string(kMaxFilterValues));
  }
  Sql where(" WHERE d.workspace_id = ");
  where.Bind(OrDefault(f.workspace_id));
  if (!f.structure_ids.empty()) (where += " AND d.structure_id IN ").List(f.structure_ids);
  if (!f.exclude_structure_ids.empty()) {
    (where += " AND d.structure_id NOT IN ").List(f.exclude_structure_ids);
  }
  if (!f.demonstrators.empty()) (where += " AND d.demonstrator IN ").List(f.demonstrators);
  if (!f.sources.empty()) {
    std::vector<int64_t> sources;
    for (DemoSource s : f.sources) sources.push_back(static_cast<int64_t>(s));
    (where += " AND d.source IN ").List(sources);
  }
  if (f.start_ms) (where += " AND d.create_time_ms >= ").Bind(*f.start_ms);
  if (f.end_ms) (where += " AND d.create_time_ms < ").Bind(*f.end_ms);
  return where;
}

Sql StructureWhere(const StructureFilter& f) {
  Sql where(" WHERE s.workspace_id = ");
  where.Bind(OrDefault(f.workspace_id));
  switch (f.presence) {
    case StructureFilter::Presence::kAll:
      break;
    case StructureFilter::Presence::kWith:
      where += " AND EXISTS (SELECT 1 FROM demonstrations d WHERE d.structure_id = s.id)";
      break;
    case StructureFilter::Presence::kWithout:
      where += " AND NOT EXISTS (SELECT 1 FROM demonstrations d WHERE d.structure_id = s.id)";
      break;
  }
  if (f.min_blocks > 0) (where += " AND s.block_count >= ").Bind(int64_t{f.min_blocks});
  if (f.max_blocks > 0) (where += " AND s.block_count <= ").Bind(int64_t{f.max_blocks});
  return where;
}

// ---- Rows ----

const std::string_view kWorkspaceColumns =
    "SELECT id, levels, rows, cols, block_types, display_name FROM workspaces";
const std::string_view kStructureColumns =
    "SELECT s.id, s.workspace_id, s.grid, s.label, s.block_count, s.create_time_ms, "
    "(SELECT COUNT(*) FROM demonstrations d WHERE d.structure_id = s.id) FROM structures s";
const std::string_view kDemoColumns =
    "SELECT d.id, d.workspace_id, d.structure_id, d.structure_label, d.demonstrator, d.source, "
    "d.actions, d.create_time_ms, d.client_request_id, s.grid "
    "FROM demonstrations d JOIN structures s ON s.id = d.structure_id";
const std::string_view kModelColumns =
    "SELECT version, workspace_id, create_time_ms, training_job, metrics, architecture, "
    "artifact_size, artifact_sha256, production, promote_time_ms FROM models";
const std::string_view kStatisticsColumns =
    "SELECT d.id, d.structure_id, d.demonstrator, d.source, d.actions, s.block_count, s.label "
    "FROM demonstrations d JOIN structures s ON s.id = d.structure_id";

StatusOr<WorkspaceRecord> MakeWorkspace(std::string id, int64_t levels, int64_t rows, int64_t cols,
                                        std::string_view block_types, std::string display_name) {
  StatusOr<std::vector<BlockType>> types = DecodeBlockTypes(block_types);
  if (!types.ok()) return types.status().WithContext("workspace " + Quoted(id));
  StatusOr<WorkspaceSpec> spec = WorkspaceSpec::Create(
      static_cast<int>(levels), static_cast<int>(rows), static_cast<int>(cols), std::move(*types));
  if (!spec.ok()) {
    return Status::DataLoss("workspace " + Quoted(id) +
                            ": stored spec is invalid: " + spec.status().message());
  }
  return WorkspaceRecord{std::move(id), std::move(*spec), std::move(display_name)};
}

StatusOr<Structure> ParseStoredGrid(const WorkspaceSpec& spec, std::string_view grid,
                                    const std::string& where) {
  StatusOr<Structure> structure = Structure::Parse(spec, grid);
  if (!structure.ok()) {
    return Status::DataLoss(where + ": stored grid is invalid: " + structure.status().message());
  }
  return structure;
}

// ---- Workspace cache ----

std::optional<WorkspaceRecord> WorkspaceCache::Find(const std::string& id) {
  std::lock_guard<std::mutex> lock(mu_);
  auto it = map_.find(id);
  if (it == map_.end()) return std::nullopt;
  return it->second;
}

void WorkspaceCache::Put(const WorkspaceRecord& r) {
  std::lock_guard<std::mutex> lock(mu_);
  map_.insert_or_assign(r.id, r);
}

// ---- Statistics ----

Status StatisticsBuilder::Add(int64_t demo_id, int64_t structure_id, std::string_view demonstrator,
                              int64_t source, std::string_view actions, int64_t block_count,
                              std::string_view label) {
  if (stats_.per_structure.empty() || stats_.per_structure.back().structure_id != structure_id) {
    FinishStructure();
    Store::StructureStatistics s;
    s.structure_id = structure_id;
    s.block_count = static_cast<int>(block_count);
    s.label = std::string(label);
    stats_.per_structure.push_back(std::move(s));
  }
  std::vector<int> ids;
  Status decoded = DecodeActionIds(actions, spec_.action_count(), &ids);
  if (!decoded.ok()) return decoded.WithContext("demonstration " + std::to_string(demo_id));
  ++stats_.demonstrations;
  stats_.state_action_pairs += static_cast<int64_t>(ids.size());
  ++stats_.by_source[std::string(DemoSourceName(static_cast<DemoSource>(source)))];
  ++stats_.by_demonstrator[std::string(demonstrator)];
  ++stats_.by_block_count[stats_.per_structure.back().block_count];
  orders_.push_back(std::move(ids));
  return Status::Ok();
}

void StatisticsBuilder::FinishStructure() {
  if (orders_.empty()) return;
  Store::StructureStatistics& s = stats_.per_structure.back();
  s.agreement = ComputeOrderAgreement(orders_);
  if (s.agreement.demonstrations >= 2) {
    ++stats_.structures_compared;
    agreement_sum_ += s.agreement.pairwise_order_agreement;
    modal_sum_ += s.agreement.modal_order_share;
  }
  orders_.clear();
}

Store::Statistics StatisticsBuilder::Finish() {
  FinishStructure();
  if (stats_.structures_compared > 0) {
    const auto n = static_cast<double>(stats_.structures_compared);
    stats_.mean_pairwise_order_agreement = agreement_sum_ / n;
    stats_.mean_modal_order_share = modal_sum_ / n;
  }
  return std::move(stats_);
}

}  // namespace robotteam::storage::internal
