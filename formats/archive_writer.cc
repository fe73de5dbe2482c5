#include "formats/archive_writer.h"

#include "formats/tar.h"

#include <algorithm>
#include <fstream>
#include <set>
#include <sys/stat.h>
#include <system_error>
#include <zip.h>

namespace panconvert {

namespace fs = std::filesystem;

ArchiveMembers CollectFolderMembers(const fs::path& dir,
                                    const std::string& prefix) {
  std::vector<fs::path> files;
  std::error_code error;
  for (fs::recursive_directory_iterator it(dir, error), end;
       !error && it != end;
       it.increment(error)) {
    if (it->is_regular_file()) files.push_back(it->path());
  }
  if (error) throw FileError(dir, "cannot list folder: " + error.message());
  std::sort(files.begin(), files.end());
  ArchiveMembers members;
  for (const fs::path& file : files) {
    members.emplace_back(prefix + file.lexically_relative(dir).generic_string(),
                         ReadFileBytes(file));
  }
  return members;
}

namespace {

// Closes (discarding) a zip being written unless released.
struct ZipWriteHandle {
  zip_t* zip = nullptr;
  ~ZipWriteHandle() {
    if (zip != nullptr) zip_discard(zip);
  }
};

void AddZipEntry(zip_t* zip,
                 const fs::path& path,
                 const std::string& name,
                 const Bytes* data) {
  zip_int64_t index = -1;
  if (data == nullptr) {
    index = zip_dir_add(zip, name.c_str(), ZIP_FL_ENC_UTF_8);
  } else {
    zip_source_t* source =
        zip_source_buffer(zip, data->data(), data->size(), 0);
    if (source != nullptr) {
      index = zip_file_add(zip, name.c_str(), source, ZIP_FL_ENC_UTF_8);
      if (index < 0) zip_source_free(source);
    }
  }
  const uint32_t mode = data == nullptr ? (S_IFDIR | 0755) : (S_IFREG | 0644);
  if (index < 0 ||
      zip_file_set_external_attributes(zip,
                                       static_cast<zip_uint64_t>(index),
                                       0,
                                       ZIP_OPSYS_UNIX,
                                       mode << 16) != 0 ||
      zip_file_set_mtime(zip, static_cast<zip_uint64_t>(index), 315532800, 0) !=
          0) {
    throw FileError(path, "cannot add '" + name + "': " + zip_strerror(zip));
  }
}

}  // namespace

void WriteZipArchive(const fs::path& path, const ArchiveMembers& members) {
  int code = 0;
  ZipWriteHandle handle;
  handle.zip = zip_open(path.c_str(), ZIP_CREATE | ZIP_TRUNCATE, &code);
  if (handle.zip == nullptr) {
    throw FileError(
        path, "cannot create zip (libzip error " + std::to_string(code) + ")");
  }
  std::set<std::string> folders;
  for (const auto& [name, data] : members) {
    for (size_t slash = name.find('/'); slash != std::string::npos;
         slash = name.find('/', slash + 1)) {
      const std::string folder = name.substr(0, slash + 1);
      if (folders.insert(folder).second) {
        AddZipEntry(handle.zip, path, folder, nullptr);
      }
    }
    AddZipEntry(handle.zip, path, name, &data);
  }
  if (zip_close(handle.zip) != 0) {
    throw FileError(
        path, std::string("cannot write zip: ") + zip_strerror(handle.zip));
  }
  handle.zip = nullptr;
}

void WriteTarArchive(const fs::path& path, const ArchiveMembers& members) {
  std::ofstream out(path, std::ios::binary | std::ios::trunc);
  if (!out) throw FileError(path, "cannot open for writing");
  TarWriter writer([&out](ByteSpan bytes) {
    out.write(reinterpret_cast<const char*>(bytes.data()),
              static_cast<std::streamsize>(bytes.size()));
  });
  for (const auto& [name, data] : members) writer.AddMember(name, data);
  writer.Finish();
  out.close();
  if (!out) throw FileError(path, "write failed");
}

}  // namespace panconvert
