#include "core/robots/cell.h"

#include <vector>

namespace robotteam::robots {

const char* BlockAreaName(BlockArea a) {
  switch (a) {
    case BlockArea::kMaterial: return "material";
    case BlockArea::kUnloading: return "unloading";
    case BlockArea::kCarried: return "carried";
    case BlockArea::kConstruction: return "construction";
  }
  return "?";
}

BlockState* WorldModel::Find(int id) {
  for (BlockState& b : blocks) {
    if (b.id == id) return &b;
  }
  return nullptr;
}

const BlockState* WorldModel::Find(int id) const {
  return const_cast<WorldModel*>(this)->Find(id);
}

void WorldModel::Put(const BlockState& b) {
  if (BlockState* known = Find(b.id)) {
    *known = b;
  } else {
    blocks.push_back(b);
  }
  if (BlocksTheWay(b.area)) {
    map.SetBlock(b.id, BlockFootprint(b.pose));
  } else {
    map.RemoveBlock(b.id);
  }
}

void WorldModel::Erase(int id) {
  map.RemoveBlock(id);
  std::erase_if(blocks, [id](const BlockState& b) { return b.id == id; });
}

}  // namespace robotteam::robots
