import Foundation
#if canImport(CoreML)
import CoreML
#endif

/// Compiled Core ML models, kept across app starts: an `.mlpackage` is compiled once per model version and
/// the `.mlmodelc` reused, instead of compiling at every start.
///
/// Key: the package's name, its `com.smartposer.toolkit_version` (when found in the package), its total
/// size in bytes and a 64-bit FNV-1a digest of every file (relative path and contents). Any change to the
/// package (a new export, new weights, new metadata) gives a new key; the entry of an older key with the
/// same name is removed when the new one is stored. The digest is for cache identity, not security.
/// Sendable: models may be loaded from any task (the count of compiles is kept under a lock).
public final class CompiledModelCache: Sendable {
    /// The folder holding `<name>-<version>-<size>-<digest>.mlmodelc` entries.
    public let directory: URL
    private let compile: @Sendable (URL) throws -> URL
    private let compiles = Locked(0)
    /// How many times this cache compiled a model (tests and diagnostics).
    public var compileCount: Int { compiles.current }

    /// - Parameters:
    ///   - directory: where entries live (created when needed).
    ///   - compile: the compiler; Core ML's `MLModel.compileModel(at:)` by default (its output is a
    ///     temporary `.mlmodelc`, moved into the cache).
    public init(directory: URL, compile: @escaping @Sendable (URL) throws -> URL = CompiledModelCache.coreMLCompile) {
        self.directory = directory
        self.compile = compile
    }

    /// Core ML's compiler (`MLModel.compileModel(at:)`); watchOS cannot compile on device: bundle a `.mlmodelc`.
    public static func coreMLCompile(_ url: URL) throws -> URL {
        #if os(watchOS)
        throw SmartPoserError.platformUnavailable("Core ML model compilation on watchOS (bundle a compiled .mlmodelc)")
        #else
        do { return try MLModel.compileModel(at: url) } catch { throw SmartPoserError.fromPlatform(error) }
        #endif
    }

    /// `<caches>/SmartPoserKit/CompiledModels` in the app's caches directory.
    public static var standard: CompiledModelCache {
        let caches = FileManager.default.urls(for: .cachesDirectory, in: .userDomainMask).first ?? FileManager.default.temporaryDirectory
        return CompiledModelCache(directory: caches.appendingPathComponent("SmartPoserKit/CompiledModels", isDirectory: true))
    }

    /// The cache key of a model package (or model file).
    public func key(for package: URL) throws -> String {
        let fm = FileManager.default
        var isDir: ObjCBool = false
        guard fm.fileExists(atPath: package.path, isDirectory: &isDir) else {
            throw SmartPoserError.modelMismatch("\(package.path): no such model")
        }
        var files: [(String, URL)] = []
        if isDir.boolValue {
            guard let walker = fm.enumerator(at: package, includingPropertiesForKeys: [.isRegularFileKey]) else {
                throw SmartPoserError.modelMismatch("\(package.path): cannot list the package")
            }
            let base = package.standardizedFileURL.path
            for case let url as URL in walker {
                guard (try? url.resourceValues(forKeys: [.isRegularFileKey]))?.isRegularFile == true else { continue }
                files.append((String(url.standardizedFileURL.path.dropFirst(base.count)), url))
            }
        } else {
            files.append((package.lastPathComponent, package))
        }
        files.sort { $0.0 < $1.0 }
        var digest = FNV1a64()
        var size = 0
        var version: String?
        for (rel, url) in files {
            let data: Data
            do { data = try Data(contentsOf: url) } catch { throw SmartPoserError.modelMismatch("\(url.path): cannot read (\(error.localizedDescription))") }
            digest.add(Data(rel.utf8))
            digest.add(data)
            size += data.count
            if version == nil { version = Self.toolkitVersion(in: data) }
        }
        let name = package.deletingPathExtension().lastPathComponent
        return "\(name)-v\(version ?? "unknown")-\(size)-\(String(format: "%016llx", digest.value))"
    }

    /// The compiled model for `package`: the cached entry, or a fresh compile stored under its key.
    public func compiledModel(for package: URL) throws -> URL {
        let fm = FileManager.default
        let key = try key(for: package)
        let target = directory.appendingPathComponent(key + ".mlmodelc", isDirectory: true)
        if fm.fileExists(atPath: target.path) { return target }
        let fresh = try compile(package)
        compiles.withLock { $0 += 1 }
        do {
            try fm.createDirectory(at: directory, withIntermediateDirectories: true)
            let prefix = package.deletingPathExtension().lastPathComponent + "-v"
            for old in (try? fm.contentsOfDirectory(atPath: directory.path)) ?? [] where old.hasPrefix(prefix) {
                try? fm.removeItem(at: directory.appendingPathComponent(old))
            }
            do { try fm.moveItem(at: fresh, to: target) } catch { try fm.copyItem(at: fresh, to: target) }
        } catch {
            return fresh  // an unwritable cache still gives a usable model
        }
        return target
    }

    /// The value of `com.smartposer.toolkit_version` in a Core ML spec's user metadata (a protobuf map
    /// entry: the key string, then field 2 (tag 0x12), a one-byte length and the value), if present.
    static func toolkitVersion(in data: Data) -> String? {
        let key = Data(Layout.metadataKeyToolkitVersion.utf8)
        guard let r = data.range(of: key) else { return nil }
        var i = r.upperBound
        guard i + 2 <= data.endIndex, data[i] == 0x12 else { return nil }
        let n = Int(data[i + 1])
        i += 2
        guard n < 0x80, i + n <= data.endIndex, let s = String(data: data[i..<(i + n)], encoding: .utf8) else { return nil }
        let safe = s.filter { $0.isLetter || $0.isNumber || $0 == "." || $0 == "_" }
        return safe.isEmpty ? nil : safe
    }
}
