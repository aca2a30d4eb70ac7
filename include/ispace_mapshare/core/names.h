/** \file
 * \brief The closest known name to a misspelt one, for errors that say what was meant.
 */
#pragma once

#include <algorithm>
#include <string>
#include <vector>

namespace ispace_mapshare {

/** \brief Levenshtein distance (case-sensitive). */
inline size_t editDistance(const std::string& a, const std::string& b) {
  std::vector<size_t> row(b.size() + 1);
  for (size_t j = 0; j <= b.size(); ++j) row[j] = j;
  for (size_t i = 1; i <= a.size(); ++i) {
    size_t diag = row[0];
    row[0] = i;
    for (size_t j = 1; j <= b.size(); ++j) {
      const size_t up = row[j];
      row[j] = std::min({row[j] + 1, row[j - 1] + 1, diag + (a[i - 1] == b[j - 1] ? 0 : 1)});
      diag = up;
    }
  }
  return row[b.size()];
}

/** \brief The entry of \a known closest to \a name ("" when \a known is empty). */
inline std::string closestName(const std::string& name, const std::vector<std::string>& known) {
  std::string best;
  size_t d = static_cast<size_t>(-1);
  for (const auto& k : known) {
    const size_t e = editDistance(name, k);
    if (e < d) {
      d = e;
      best = k;
    }
  }
  return best;
}

}  // namespace ispace_mapshare
